"""Node configuration: identity, fleet secret, Zenoh endpoints, lease and limits, validated once."""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from swarmlink.heartbeat import MAX_LEASE_MS, MIN_LEASE_MS

Role = Literal["drone", "operator"]

_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}")
MIN_SECRET_BYTES = 16
DEFAULT_MAX_PAYLOAD = 2**20  # an auction of a plant's passes (StartAuction) is a few 100 KiB


@dataclasses.dataclass(frozen=True, kw_only=True)
class SwarmLinkConfig:
    """Everything one SwarmLink node needs; the constructor raises ValueError on a bad value.

    `drone_id` and `fleet_id` become Zenoh key chunks, so they are restricted to
    letters, digits, `_`, `.` and `-`. `fleet_secret` authenticates every
    message (HMAC-SHA256) and must be at least 16 bytes. `lease_ms` is the Zenoh
    link lease this node announces and the one its heartbeats announce (it beats
    four times per lease): peers declare it lost at most the lease plus one
    heartbeat interval after it falls silent. `staleness_s` bounds how old (or
    how far in the future, by the receiver's clock) a message's send time may
    be. `incarnation` overrides the default (wall-clock microseconds at start),
    e.g. with a persisted counter; it must differ at every start.
    `express` sends each frame at once instead of letting Zenoh batch; batching
    measured as fast for lone messages and twice the throughput in bursts.
    """

    drone_id: str
    fleet_id: str
    fleet_secret: bytes = dataclasses.field(repr=False)
    role: Role = "drone"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    multicast_interface: str | None = None
    zenoh_config: Path | None = None
    lease_ms: int = 1000
    max_payload: int = DEFAULT_MAX_PAYLOAD
    staleness_s: float = 30.0
    incarnation: int | None = None
    express: bool = False
    key_prefix: str = "pvswarm"

    def __post_init__(self) -> None:
        for name in ("drone_id", "fleet_id", "key_prefix"):
            value = getattr(self, name)
            if not isinstance(value, str) or not _ID_PATTERN.fullmatch(value):
                raise ValueError(
                    f"{name} {value!r} must be 1-64 letters, digits, '_', '.' or '-'"
                )
        if not isinstance(self.fleet_secret, bytes) or len(self.fleet_secret) < MIN_SECRET_BYTES:
            raise ValueError(f"fleet_secret must be at least {MIN_SECRET_BYTES} bytes")
        if self.role not in ("drone", "operator"):
            raise ValueError(f"role {self.role!r} must be 'drone' or 'operator'")
        for name in ("listen", "connect"):
            value = getattr(self, name)
            if isinstance(value, str) or not all(isinstance(e, str) and e for e in value):
                raise ValueError(f"{name} must be a list of endpoint strings like tcp/HOST:PORT")
            object.__setattr__(self, name, tuple(value))
        if self.zenoh_config is not None:
            object.__setattr__(self, "zenoh_config", Path(self.zenoh_config))
        if not isinstance(self.lease_ms, int) or not MIN_LEASE_MS <= self.lease_ms <= MAX_LEASE_MS:
            raise ValueError(
                f"lease_ms {self.lease_ms!r} must be an int in {MIN_LEASE_MS}..{MAX_LEASE_MS}"
            )
        if not isinstance(self.max_payload, int) or not 1 <= self.max_payload <= 16 * 2**20:
            raise ValueError(f"max_payload {self.max_payload!r} must be in 1..16 MiB")
        if not isinstance(self.staleness_s, int | float) or not (
            math.isfinite(self.staleness_s) and self.staleness_s > 0
        ):
            raise ValueError(f"staleness_s {self.staleness_s!r} must be a positive number")
        if self.incarnation is not None and (
            not isinstance(self.incarnation, int) or self.incarnation < 0
        ):
            raise ValueError(f"incarnation {self.incarnation!r} must be a non-negative int")

    @property
    def is_drone(self) -> bool:
        return self.role == "drone"

    @classmethod
    def from_mapping(
        cls,
        table: Mapping[str, Any],
        *,
        drone_id: str,
        fleet_id: str,
        fleet_secret: bytes,
        role: Role = "drone",
    ) -> SwarmLinkConfig:
        """Build from a config table such as the agent's `[swarmlink]` TOML section.

        Unknown keys and wrongly typed values raise ValueError naming the key; an
        empty `zenoh_config` string means none.
        """
        known = {f.name for f in dataclasses.fields(cls)} - {
            "drone_id", "fleet_id", "fleet_secret", "role",
        }
        unknown = sorted(set(table) - known)
        if unknown:
            raise ValueError(f"unknown swarmlink config key(s): {', '.join(unknown)}")
        kwargs: dict[str, Any] = {}
        for key, value in table.items():
            kwargs[key] = _coerce(key, value)
        try:
            return cls(
                drone_id=drone_id, fleet_id=fleet_id, fleet_secret=fleet_secret, role=role,
                **kwargs,
            )
        except TypeError as exc:
            raise ValueError(f"swarmlink config: {exc}") from None


def _coerce(key: str, value: Any) -> Any:
    """Turn a TOML-ish value into the field's type, or raise ValueError naming `key`."""
    if key in ("listen", "connect"):
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            raise ValueError(f"swarmlink.{key} must be a list of endpoint strings")
        return tuple(value)
    if key == "zenoh_config":
        if not isinstance(value, str | Path):
            raise ValueError("swarmlink.zenoh_config must be a path string")
        return Path(value) if str(value) else None
    if key == "multicast_interface":
        if not isinstance(value, str):
            raise ValueError("swarmlink.multicast_interface must be a string")
        return value or None
    if key in ("multicast_scouting", "express"):
        if not isinstance(value, bool):
            raise ValueError(f"swarmlink.{key} must be true or false")
        return value
    if key in ("lease_ms", "max_payload", "incarnation"):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ValueError(f"swarmlink.{key} must be an integer")
        return value
    if key == "staleness_s":
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise ValueError("swarmlink.staleness_s must be a number")
        return float(value)
    if key == "key_prefix" and not isinstance(value, str):
        raise ValueError("swarmlink.key_prefix must be a string")
    return value
