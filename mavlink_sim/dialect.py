"""The MAVLink 2 common dialect, imported once so every module speaks the same version."""

from __future__ import annotations

import os
from typing import Any, TypeAlias

# mavutil picks its protocol version from this variable at import time; the stub only uses
# the v2 dialect directly, but clients in the same process (tests) import mavutil.
os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink

# pymavlink is untyped: a decoded or built message is, to the type checker, Any.
MAVLinkMessage: TypeAlias = Any

AUTOPILOT_COMPID: int = mavlink.MAV_COMP_ID_AUTOPILOT1
CAMERA_COMPID: int = mavlink.MAV_COMP_ID_CAMERA

__all__ = ["AUTOPILOT_COMPID", "CAMERA_COMPID", "MAVLinkMessage", "mavlink"]
