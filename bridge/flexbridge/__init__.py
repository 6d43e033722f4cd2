"""flexsim's bridge: JSBSim (the jsbsim Python module) in lockstep with flexsim's flexible aircraft.

For your own JSBSim loop: `Flexible` (flexible.py; README "Use it from your own Python"), its
errors `BridgeError` and `DaemonError`. The rest is one job a module: wire (the protocol), client
(a session over UDP, ClientOptions), inprocess (a session with the compiled core, _core),
transport (which of the two), conversions (units), errors, fdm (JSBSim loaded and initialized),
aircraft (its properties), record (the CSV), trim, watch (a diverging run), progress (the bar),
lockstep (the frame loop and `run`), bench, plot, gym (a Gymnasium environment), and __main__ (the
command line, `python -m flexbridge`).
"""

from .client import ClientOptions, DaemonError
from .errors import BridgeError, RunStopped
from .flexible import Flexible, Loads

__all__ = ["Flexible", "Loads", "BridgeError", "DaemonError", "RunStopped", "ClientOptions"]
