"""flexsim's bridge: JSBSim (the jsbsim Python module) in lockstep with the flexsim daemon."""
