"""flexsim's bridge: JSBSim (the jsbsim Python module) in lockstep with the flexsim daemon.

One job a module: wire (the protocol), client (a session with the daemon, ClientOptions), units,
errors, fdm (JSBSim loaded and initialized), aircraft (its properties), record (the CSV), trim,
watch (a diverging run), progress (the bar), lockstep (the frame loop and `run`), bench, plot,
and __main__ (the command line, `python -m flexbridge`).
"""
