"""The local fleet simulation: stub autopilots and real agents as processes on loopback, a fault
plan injected as the mission reaches it, and the mission's report (`pvswarm sim`)."""
