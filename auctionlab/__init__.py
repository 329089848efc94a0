"""The offline auction lab: the real Auction Behavior run for N simulated drones, in process or
one Zenoh process per drone (`pvswarm auction run`, the auction benchmarks)."""
