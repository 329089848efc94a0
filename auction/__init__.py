"""The Auction Behavior: distributed allocation of waypoints to drones."""
