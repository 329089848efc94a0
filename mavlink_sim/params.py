"""PX4 parameters the stub honours, and the MAVLink parameter protocol over them (sans-IO).

Names, types and defaults are PX4's (v1.16), except where the docstring of a spec says why
not. PX4 sends INT32 values "bytewise" (the int's bytes in the float field); so does this.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass

import structlog

from mavlink_sim.dialect import MAVLinkMessage, mavlink

log = structlog.get_logger()

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: PX4 name, MAVLink type, default, accepted range and, for PX4's enums,
    the values it names (a value outside them is refused like one out of range)."""

    name: str
    type: int
    default: float
    minimum: float
    maximum: float
    values: frozenset[int] | None = None


def _f(name: str, default: float, lo: float, hi: float) -> ParamSpec:
    return ParamSpec(name, REAL32, default, lo, hi)


def _i(name: str, default: int, lo: int, hi: int) -> ParamSpec:
    return ParamSpec(name, INT32, default, lo, hi)


def _enum(name: str, default: int, *values: int) -> ParamSpec:
    return ParamSpec(name, INT32, default, min(values), max(values), frozenset(values))


PARAM_SPECS: tuple[ParamSpec, ...] = (
    _f("BAT1_CAPACITY", 5000.0, 0.0, 100000.0),
    _i("BAT1_N_CELLS", 4, 1, 14),
    _f("BAT1_V_CHARGED", 4.05, 3.0, 5.0),
    _f("BAT1_V_EMPTY", 3.6, 2.5, 4.0),
    _f("BAT_CRIT_THR", 0.07, 0.05, 0.5),
    _f("BAT_EMERGEN_THR", 0.05, 0.03, 0.5),
    _f("BAT_LOW_THR", 0.15, 0.12, 0.5),
    _f("COM_DISARM_LAND", 2.0, -1.0, 20.0),
    _f("COM_DISARM_PRFLT", 10.0, -1.0, 20.0),
    _i("COM_DL_LOSS_T", 10, 5, 300),
    _f("COM_FAIL_ACT_T", 5.0, 0.0, 25.0),
    _enum("COM_LOW_BAT_ACT", 0, 0, 2, 3),
    _enum("COM_OBL_RC_ACT", 0, 0, 1, 2, 3, 4, 5, 6, 7),
    _f("COM_OF_LOSS_T", 1.0, 0.0, 60.0),
    _i("COM_RCL_EXCEPT", 0, 0, 15),
    _enum("GF_ACTION", 2, 0, 1, 2, 3, 4, 5),
    _f("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0),
    _f("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0),
    _enum("GF_PREDICT", 1, 0, 1),
    _f("MIS_TAKEOFF_ALT", 2.5, 0.0, 500.0),
    _enum("MNT_MODE_IN", 4, -1, 0, 1, 2, 3, 4, 5),  # PX4: -1 (off); the stub has a gimbal
    _enum("MNT_MODE_OUT", 2, 0, 1, 2, 3),  # PX4: 0 (AUX); the stub's gimbal is a MAVLink device
    _f("MPC_LAND_ALT1", 10.0, 0.0, 122.0),
    _f("MPC_LAND_ALT2", 5.0, 0.0, 122.0),
    _f("MPC_LAND_SPEED", 0.7, 0.6, 5.0),
    _f("MPC_TKO_SPEED", 1.5, 1.0, 5.0),
    _f("MPC_XY_CRUISE", 5.0, 3.0, 20.0),
    _f("MPC_XY_VEL_MAX", 12.0, 0.0, 20.0),
    _f("MPC_Z_V_AUTO_DN", 1.5, 0.5, 4.0),
    _f("MPC_Z_V_AUTO_UP", 3.0, 0.5, 8.0),
    _i("MAV_SYS_ID", 1, 1, 250),
    _i("MAV_TYPE", 2, 0, 22),
    _f("NAV_ACC_RAD", 2.0, 0.05, 200.0),  # PX4 default is 10 m; MC flight hits points closer
    _enum("NAV_DLL_ACT", 0, 0, 1, 2, 3, 5, 6),
    _f("NAV_MC_ALT_RAD", 0.8, 0.05, 200.0),
    _enum("NAV_RCL_ACT", 2, 0, 1, 2, 3, 5, 6),
    _f("RTL_DESCEND_ALT", 30.0, 2.0, 100.0),
    _f("RTL_LAND_DELAY", 0.0, -1.0, 300.0),
    _f("RTL_RETURN_ALT", 60.0, 0.0, 150.0),
    _i("SYS_AUTOSTART", 10040, 0, 9999999),
    _f("TRIG_DISTANCE", 25.0, 0.0, 10000.0),
    _enum("TRIG_INTERFACE", 3, 1, 2, 3, 4),  # 3 (MAVLink) as in PX4 SITL
    _f("TRIG_INTERVAL", 40.0, 4.0, 10000.0),
    _enum("TRIG_MODE", 4, 0, 1, 2, 3, 4),  # PX4: 0 (off); the stub flies a survey camera
)

_SPECS = {spec.name: spec for spec in PARAM_SPECS}
_NAMES = sorted(_SPECS)


def encode_value(spec: ParamSpec, value: float) -> float:
    """The float PX4 puts in PARAM_VALUE.param_value for this parameter."""
    if spec.type == INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def decode_value(param_type: int, raw: float) -> float:
    """The number a PARAM_SET carries, undoing bytewise encoding for INT32."""
    if param_type == INT32:
        try:
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        except (OverflowError, struct.error):
            return math.nan
    return float(raw)


class ParamStore:
    """Current values of every parameter, validated against their specs."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._values: dict[str, float] = {name: spec.default for name, spec in _SPECS.items()}
        for name, value in (overrides or {}).items():
            if not self.set(name, value):
                raise ValueError(f"parameter {name}={value!r} is unknown or out of range")

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get_int(self, name: str) -> int:
        return int(self._values[name])

    def set(self, name: str, value: float) -> bool:
        """Set a value if the name is known and the value finite and in range."""
        spec = _SPECS.get(name)
        if spec is None or not math.isfinite(value):
            return False
        if not spec.minimum <= value <= spec.maximum:
            return False
        if spec.type == INT32 and value != int(value):
            return False
        if spec.values is not None and int(value) not in spec.values:
            return False
        self._values[name] = float(int(value)) if spec.type == INT32 else float(value)
        return True

    def snapshot(self) -> dict[str, float]:
        return dict(self._values)

    def value_message(self, name: str) -> MAVLinkMessage:
        spec = _SPECS[name]
        return mavlink.MAVLink_param_value_message(
            name.encode(),
            encode_value(spec, self._values[name]),
            spec.type,
            len(_NAMES),
            _NAMES.index(name),
        )


def _param_name(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


class ParamProtocol:
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET in, PARAM_VALUE out."""

    def __init__(self, store: ParamStore, sysid: int) -> None:
        self.store = store
        self.sysid = sysid

    def handle(self, msg: MAVLinkMessage) -> list[MAVLinkMessage]:
        kind = msg.get_type()
        if getattr(msg, "target_system", self.sysid) not in (self.sysid, 0):
            return []
        if kind == "PARAM_REQUEST_LIST":
            return [self.store.value_message(name) for name in _NAMES]
        if kind == "PARAM_REQUEST_READ":
            return self._read(msg)
        if kind == "PARAM_SET":
            return self._set(msg)
        return []

    def _read(self, msg: MAVLinkMessage) -> list[MAVLinkMessage]:
        if msg.param_index >= 0:
            if msg.param_index < len(_NAMES):
                return [self.store.value_message(_NAMES[msg.param_index])]
            log.warning("param_read_rejected", reason="index out of range", index=msg.param_index)
            return []
        name = _param_name(msg.param_id)
        if name not in _SPECS:
            log.warning("param_read_rejected", reason="unknown parameter", param=name)
            return []
        return [self.store.value_message(name)]

    def _set(self, msg: MAVLinkMessage) -> list[MAVLinkMessage]:
        name = _param_name(msg.param_id)
        spec = _SPECS.get(name)
        if spec is None:
            # PX4 answers nothing for a name it does not have; the sender times out.
            log.warning("param_set_rejected", reason="unknown parameter", param=name)
            return []
        value = decode_value(msg.param_type, msg.param_value)
        if spec.type == INT32 and msg.param_type == REAL32 and math.isfinite(value):
            value = float(round(value)) if abs(value - round(value)) < 1e-6 else value
        if not self.store.set(name, value):
            # The unchanged value tells the sender the set did not take.
            log.warning("param_set_rejected", reason="invalid value", param=name, value=value)
            return [self.store.value_message(name)]
        # PX4 echoes an accepted set twice (once from the handler, once from the param
        # system's change notification); clients ignore the second.
        return [self.store.value_message(name), self.store.value_message(name)]


def names() -> Iterable[str]:
    """Every parameter name, in PX4's (alphabetical) index order."""
    return tuple(_NAMES)


MAX_PARAM_FILE_BYTES = 1 << 20


def read_param_file(text: str, source: str = "parameter file") -> dict[str, float]:
    """Parameters from a QGroundControl .params file (`sysid compid NAME VALUE TYPE` per line,
    tab- or space-separated) or `NAME=VALUE` lines; `#` starts a comment. ValueError names the
    line of the first problem; names the stub does not know are refused, not skipped."""
    if len(text) > MAX_PARAM_FILE_BYTES:
        raise ValueError(f"{source}: more than {MAX_PARAM_FILE_BYTES} bytes")
    values: dict[str, float] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if "=" in line:
            name, _, value_text = line.partition("=")
        else:
            fields = line.split()
            if len(fields) != 5:
                raise ValueError(f"{source}:{number}: expected NAME=VALUE or 5 fields")
            name, value_text = fields[2], fields[3]
        name = name.strip()
        try:
            value = float(value_text)
        except ValueError:
            raise ValueError(f"{source}:{number}: {name}: not a number") from None
        spec = _SPECS.get(name)
        if spec is None:
            raise ValueError(f"{source}:{number}: unknown parameter {name[:40]!r}")
        if not ParamStore().set(name, value):
            raise ValueError(
                f"{source}:{number}: {name}={value:g} outside {spec.minimum:g}..{spec.maximum:g}"
                + (f" or not one of {sorted(spec.values)}" if spec.values else "")
            )
        values[name] = value
    return values

