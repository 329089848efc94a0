"""Local fleet simulation: stub autopilots and agents as separate processes on loopback."""
