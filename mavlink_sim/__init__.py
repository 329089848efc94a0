"""A PX4-flavoured stub autopilot speaking MAVLink 2 over UDP."""
