"""The agent's TOML configuration, validated on load with errors that name the bad key."""

from __future__ import annotations

import os
import re
import stat
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec

from swarmlink.config import MIN_SECRET_BYTES, Role, SwarmLinkConfig

DroneId = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,31}$")]
Percent = Annotated[float, msgspec.Meta(ge=0.0, le=100.0)]
PositiveFloat = Annotated[float, msgspec.Meta(gt=0.0)]

AUTOPILOT_URL = re.compile(r"^(udpin|udpout|tcpin|tcpout)://[^\s:]+:\d{1,5}$|^serial://[^\s:]+(:\d+)?$")
ZENOH_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/\S+$")


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the key and what is wrong."""


class _Table(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    pass


class AutopilotConfig(_Table):
    url: str = "udpin://127.0.0.1:14540"
    mavsdk_sysid: Annotated[int, msgspec.Meta(ge=1, le=255)] = 245
    mavsdk_compid: Annotated[int, msgspec.Meta(ge=1, le=255)] = 190
    connect_timeout_s: PositiveFloat = 30.0
    command_retries: Annotated[int, msgspec.Meta(ge=0, le=10)] = 2


class FlightConfig(_Table):
    altitude_m: Annotated[float, msgspec.Meta(gt=0.0, le=120.0)] = 20.0
    cruise_speed_m_s: Annotated[float, msgspec.Meta(gt=0.0, le=25.0)] = 8.0
    acceptance_radius_m: Annotated[float, msgspec.Meta(gt=0.0, le=20.0)] = 1.5
    battery_reserve_pct: Percent = 25.0
    endurance_s: Annotated[float, msgspec.Meta(gt=0.0, le=36_000.0)] = 1200.0
    capture_hover_s: Annotated[float, msgspec.Meta(ge=0.0, le=60.0)] = 1.0
    battery_check_interval_s: PositiveFloat = 2.0


class CameraConfig(_Table):
    source: Literal["sim", "dir", "opencv"] = "sim"
    kind: Literal["rgb", "thermal"] = "rgb"
    path: str = ""
    width: Annotated[int, msgspec.Meta(ge=32, le=10_000)] = 640
    height: Annotated[int, msgspec.Meta(ge=32, le=10_000)] = 512
    timeout_s: PositiveFloat = 10.0


class AuctionSettings(_Table):
    objective: Literal["makespan", "total-distance"] = "makespan"
    scope: Literal["remaining", "orphaned"] = "remaining"
    plugin: str = ""


class MissionSettings(_Table):
    max_attempts: Annotated[int, msgspec.Meta(ge=1, le=20)] = 3
    bad_camera_after: Annotated[int, msgspec.Meta(ge=1, le=100)] = 3
    partition_policy: Literal["conservative", "optimistic"] = "conservative"
    partition_grace_s: Annotated[float, msgspec.Meta(ge=0.0)] = 60.0
    on_stranded: Literal["wait", "fail"] = "wait"


class ServiceSettings(_Table):
    on_stop: Literal["land", "rtl", "hand-off"] = "land"


class AgentConfig(_Table):
    drone_id: DroneId
    fleet_id: Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")]
    fleet_secret_file: str
    data_dir: str = ""
    time_scale: Annotated[float, msgspec.Meta(gt=0.0, le=100.0)] = 1.0
    autopilot: AutopilotConfig = msgspec.field(default_factory=AutopilotConfig)
    swarmlink: dict[str, Any] = msgspec.field(default_factory=dict)
    flight: FlightConfig = msgspec.field(default_factory=FlightConfig)
    camera: CameraConfig = msgspec.field(default_factory=CameraConfig)
    quality: dict[str, dict[str, Any]] = msgspec.field(default_factory=dict)
    auction: AuctionSettings = msgspec.field(default_factory=AuctionSettings)
    mission: MissionSettings = msgspec.field(default_factory=MissionSettings)
    service: ServiceSettings = msgspec.field(default_factory=ServiceSettings)

    def swarmlink_config(self, fleet_secret: bytes, role: Role = "drone") -> SwarmLinkConfig:
        """The SwarmLink node settings from the `[swarmlink]` table (ValueError names the key)."""
        return SwarmLinkConfig.from_mapping(
            self.swarmlink, drone_id=self.drone_id, fleet_id=self.fleet_id,
            fleet_secret=fleet_secret, role=role,
        )

    def read_fleet_secret(self) -> bytes:
        """The fleet secret's bytes; refuses a missing, empty or world-readable file."""
        return read_secret_file(Path(self.fleet_secret_file), key="fleet_secret_file")


def read_secret_file(path: Path, *, key: str) -> bytes:
    try:
        info = path.stat()
        data = path.read_bytes().strip()
    except OSError as exc:
        raise ConfigError(f"{key}: cannot read {path}: {exc.strerror}") from None
    if info.st_mode & stat.S_IROTH:
        raise ConfigError(f"{key}: {path} is readable by everyone; chmod 600 it")
    if len(data) < 16:
        raise ConfigError(f"{key}: {path} holds {len(data)} bytes; a fleet secret needs >= 16")
    return data


def _key_of(error: msgspec.ValidationError) -> str:
    """msgspec says `at $.flight.altitude_m`; operators know it as `flight.altitude_m`."""
    return str(error).replace(" - at `$.", " - at `").replace("`$`", "`(top level)`")


def _check_semantics(cfg: AgentConfig) -> None:
    if not AUTOPILOT_URL.match(cfg.autopilot.url):
        raise ConfigError(
            f"autopilot.url: {cfg.autopilot.url!r} is not a MAVSDK connection URL "
            "(udpin://HOST:PORT, udpout://HOST:PORT, tcpin://HOST:PORT or serial:///dev/X:BAUD)"
        )
    for key in ("listen", "connect"):
        endpoints = cfg.swarmlink.get(key, [])
        for endpoint in endpoints if isinstance(endpoints, list) else []:
            if not isinstance(endpoint, str) or not ZENOH_ENDPOINT.match(endpoint):
                raise ConfigError(
                    f"swarmlink.{key}: {endpoint!r} is not a Zenoh endpoint "
                    "(e.g. tcp/127.0.0.1:7447)"
                )
    try:
        cfg.swarmlink_config(b"\0" * MIN_SECRET_BYTES)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if cfg.camera.source in ("dir", "opencv") and not cfg.camera.path:
        raise ConfigError(f"camera.path: required when camera.source = {cfg.camera.source!r}")
    from auction.registry import PLUGINS

    if cfg.auction.plugin and cfg.auction.plugin not in PLUGINS:
        raise ConfigError(f"auction.plugin: {cfg.auction.plugin!r} is not one of "
                          f"{', '.join(sorted(PLUGINS))} (or leave it empty: auction.objective)")
    unknown_kinds = set(cfg.quality) - {"rgb", "thermal"}
    if unknown_kinds:
        raise ConfigError(f"quality: unknown table(s) {sorted(unknown_kinds)}; use rgb or thermal")


def parse_config(data: dict[str, Any], *, base_dir: Path | None = None) -> AgentConfig:
    """Validate a decoded TOML document; relative paths are taken from `base_dir`."""
    try:
        cfg = msgspec.convert(data, AgentConfig)
    except msgspec.ValidationError as exc:
        raise ConfigError(_key_of(exc)) from None
    if not cfg.data_dir:
        state_dir = os.environ.get("STATE_DIRECTORY", "").split(":")[0]
        if not state_dir:
            raise ConfigError("data_dir: required (or run under systemd with StateDirectory=)")
        cfg = msgspec.structs.replace(cfg, data_dir=state_dir)
    if base_dir is not None:
        def resolve(p: str) -> str:
            return p if not p or os.path.isabs(p) else str((base_dir / p).resolve())

        swarmlink = dict(cfg.swarmlink)
        if isinstance(swarmlink.get("zenoh_config"), str):
            swarmlink["zenoh_config"] = resolve(swarmlink["zenoh_config"])
        camera = cfg.camera
        if camera.source == "dir":
            camera = msgspec.structs.replace(camera, path=resolve(camera.path))
        cfg = msgspec.structs.replace(
            cfg, fleet_secret_file=resolve(cfg.fleet_secret_file), data_dir=resolve(cfg.data_dir),
            swarmlink=swarmlink, camera=camera,
        )
    _check_semantics(cfg)
    return cfg


def load_config(path: Path) -> AgentConfig:
    """Read and validate an agent TOML file."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return parse_config(data, base_dir=path.parent)


class OperatorConfig(msgspec.Struct, kw_only=True):
    """What `pvswarm mission ...` needs: the fleet, its secret and how to reach the drones.

    An agent's own config file works too (its other keys are ignored), so a crew can use
    one drone's file on the laptop.
    """

    fleet_id: Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")]
    fleet_secret_file: str
    operator_id: Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,31}$")] = (
        "operator"
    )
    swarmlink: dict[str, Any] = msgspec.field(default_factory=dict)

    def swarmlink_config(self) -> SwarmLinkConfig:
        secret = read_secret_file(Path(self.fleet_secret_file), key="fleet_secret_file")
        return SwarmLinkConfig.from_mapping(
            self.swarmlink, drone_id=self.operator_id, fleet_id=self.fleet_id,
            fleet_secret=secret, role="operator",
        )


def load_operator_config(path: Path, fleet_id: str | None = None) -> OperatorConfig:
    """Read an operator (or agent) TOML file; `fleet_id` overrides the file's."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    if fleet_id is not None:
        data["fleet_id"] = fleet_id
    try:
        cfg = msgspec.convert(data, OperatorConfig)
    except msgspec.ValidationError as exc:
        raise ConfigError(f"{path}: {_key_of(exc)}") from None
    secret = cfg.fleet_secret_file
    if secret and not os.path.isabs(secret):
        cfg = msgspec.structs.replace(cfg, fleet_secret_file=str((path.parent / secret).resolve()))
    try:
        cfg.swarmlink_config()
    except ValueError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return cfg
