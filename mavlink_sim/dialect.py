"""The MAVLink 2 common dialect, imported once so every module speaks the same version."""

from __future__ import annotations

import os

# mavutil picks its protocol version from this variable at import time; the stub only uses
# the v2 dialect directly, but clients in the same process (tests) import mavutil.
os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

MAVLinkMessage = mavlink.MAVLink_message

AUTOPILOT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
CAMERA_COMPID = mavlink.MAV_COMP_ID_CAMERA

__all__ = ["AUTOPILOT_COMPID", "CAMERA_COMPID", "MAVLinkMessage", "mavlink"]
