"""The agent's TOML configuration, validated on load with errors that name the bad key.

Config files are read through `bounded` (`CONFIG_LIMITS`: size, UTF-8, nesting, number
length) before TOML parses them; then every value is checked (types and ranges, finite
numbers, paths without NUL bytes, folders that must exist, both `[quality.*]` tables), so a
mistake is one line naming the file and the key, and `pvswarm agent` exits 78 on it.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import msgspec

from bounded import (
    InputError,
    Limits,
    clip,
    decode_text,
    find_non_finite,
    one_line,
    parse_toml,
    read_bytes,
)
from survey.camera import PRESETS, CameraModel, camera_from_mapping, camera_preset
from swarmlink.config import MIN_SECRET_BYTES, Role, SwarmLinkConfig

if TYPE_CHECKING:
    from auction.run import CoreConfig

DroneId = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,31}$")]
Percent = Annotated[float, msgspec.Meta(ge=0.0, le=100.0)]
PositiveFloat = Annotated[float, msgspec.Meta(gt=0.0)]

AUTOPILOT_URL = re.compile(r"^(udpin|udpout|tcpin|tcpout)://[^\s:]+:\d{1,5}$|^serial://[^\s:]+(:\d+)?$")
ZENOH_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/\S+$")
CONFIG_LIMITS = Limits(max_bytes=2**20, max_depth=8, max_containers=10_000,
                       max_values=100_000, max_number_chars=40)
MAX_SECRET_FILE_BYTES = 4096
SECRET_LIMITS = Limits(max_bytes=MAX_SECRET_FILE_BYTES)


CAMERA_MODEL_KEYS = ("width_px", "height_px", "pixel_pitch_um", "focal_mm", "exposure_ms")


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
    heading_offset_deg: Annotated[float, msgspec.Meta(ge=-180.0, le=180.0)] = 0.0
    """Added to the row-aligned heading of every pass and point leg (90: the image's long
    side along the rows instead of across)."""
    swap_time_s: Annotated[float, msgspec.Meta(ge=0.0, le=3600.0)] = 0.0
    """Batteries are swapped on the ground in this long (0: no swaps, a drone whose battery
    cannot finish its route hands it off); with swaps a route is flown in sorties
    (`agent.sorties`)."""
    crews: Annotated[int, msgspec.Meta(ge=1, le=100)] = 1
    """People swapping batteries at once (drones that land together queue)."""


class CameraConfig(_Table):
    """Where frames come from, and the camera model (`preset`, or the keys `width_px`,
    `height_px`, `pixel_pitch_um`, `focal_mm`, `exposure_ms` with `kind`, as
    `survey.camera` takes them): with a model, each capture records its ground footprint
    and GSD, `kind` and the sim's frame size follow the model. `gimbal_pitch_deg` is the
    pitch the gimbal is held at (-90 = nadir), recorded as the camera's where no gimbal
    reports its own.

    `source = "mavlink"` triggers the MAVLink camera of component `camera_component` and
    takes each frame's pose from its CAMERA_IMAGE_CAPTURED; `images` says where its image
    bytes come from: `dir` (the folder `path` the camera writes to) or `sim` (rendered at
    the reported pose). A `dir` folder's file is a trigger's when taken within
    `match_window_s` of it."""

    source: Literal["sim", "dir", "opencv", "mavlink"] = "sim"
    images: Literal["sim", "dir"] = "sim"
    camera_component: Annotated[int, msgspec.Meta(ge=1, le=255)] = 100
    match_window_s: Annotated[float, msgspec.Meta(gt=0.0, le=60.0)] = 2.0
    kind: Literal["rgb", "thermal"] = "rgb"
    path: str = ""
    width: Annotated[int, msgspec.Meta(ge=32, le=10_000)] = 640
    height: Annotated[int, msgspec.Meta(ge=32, le=10_000)] = 512
    timeout_s: PositiveFloat = 10.0
    preset: str = ""
    width_px: Annotated[int, msgspec.Meta(ge=0, le=20_000)] = 0
    height_px: Annotated[int, msgspec.Meta(ge=0, le=20_000)] = 0
    pixel_pitch_um: Annotated[float, msgspec.Meta(ge=0.0, le=100.0)] = 0.0
    focal_mm: Annotated[float, msgspec.Meta(ge=0.0, le=1000.0)] = 0.0
    exposure_ms: Annotated[float, msgspec.Meta(ge=0.0, le=100.0)] = 0.0
    gimbal_pitch_deg: Annotated[float, msgspec.Meta(ge=-90.0, le=0.0)] = -90.0

    @property
    def reads_folder(self) -> bool:
        """Frames come from files the camera writes to the folder `path`."""
        return self.source == "dir" or (self.source == "mavlink" and self.images == "dir")

    def model(self) -> CameraModel | None:
        """The camera model, or None when neither a preset nor the keys are given;
        ValueError names the key that is wrong."""
        keys = {k: getattr(self, k) for k in CAMERA_MODEL_KEYS}
        given = [k for k, v in keys.items() if v]
        if self.preset:
            if given:
                raise ValueError(f"camera.{given[0]}: a camera given by preset takes no "
                                 "model keys")
            if self.preset not in PRESETS:
                raise ValueError(f"camera.preset: {self.preset!r} is not a camera preset "
                                 f"({', '.join(PRESETS)})")
            return camera_preset(self.preset)
        if not given:
            return None
        missing = [k for k, v in keys.items() if not v]
        if missing:
            raise ValueError(f"camera.{missing[0]}: required with the other camera model keys "
                             f"({', '.join(CAMERA_MODEL_KEYS)})")
        return camera_from_mapping({"kind": self.kind, **keys}, name="camera")


class AuctionSettings(_Table):
    """What is auctioned and by which rule; and how long an auction waits for its members
    (wall seconds, whatever `time_scale`: a member is slow on a busy CPU, not in simulated
    time): a round stalls `round_timeout_s` plus `round_timeout_per_member_s` per participant
    before its silent members are excluded, a participant unreachable at the start gets
    `absent_grace_s`, and the whole auction fails after `auction_timeout_s`."""

    objective: Literal["makespan", "total-distance"] = "makespan"
    scope: Literal["remaining", "orphaned"] = "remaining"
    plugin: str = ""
    round_timeout_s: Annotated[float, msgspec.Meta(gt=0.0, le=600.0)] = 5.0
    round_timeout_per_member_s: Annotated[float, msgspec.Meta(ge=0.0, le=60.0)] = 0.25
    absent_grace_s: Annotated[float, msgspec.Meta(gt=0.0, le=600.0)] = 3.0
    auction_timeout_s: Annotated[float, msgspec.Meta(gt=0.0, le=3600.0)] = 120.0

    def core_config(self) -> CoreConfig:
        """The auction core's timeouts from this table (the rest at the core's defaults)."""
        from auction.run import CoreConfig

        return CoreConfig(round_timeout_s=self.round_timeout_s,
                          round_timeout_per_member_s=self.round_timeout_per_member_s,
                          absent_grace_s=self.absent_grace_s,
                          auction_timeout_s=self.auction_timeout_s)


class MissionSettings(_Table):
    max_attempts: Annotated[int, msgspec.Meta(ge=1, le=20)] = 3
    bad_camera_after: Annotated[int, msgspec.Meta(ge=1, le=100)] = 3
    partition_policy: Literal["conservative", "optimistic"] = "conservative"
    partition_grace_s: Annotated[float, msgspec.Meta(ge=0.0)] = 60.0
    on_stranded: Literal["wait", "fail"] = "wait"


class ServiceSettings(_Table):
    on_stop: Literal["land", "rtl", "hand-off"] = "land"


class PreflightSettings(_Table):
    """`accept`: failsafe parameters whose refusal the integrator takes on (a warning then)."""

    accept: list[str] = msgspec.field(default_factory=list)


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
    preflight: PreflightSettings = msgspec.field(default_factory=PreflightSettings)

    def camera_model(self) -> CameraModel | None:
        """The drone's camera model (see CameraConfig), checked when the config loads."""
        return self.camera.model()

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
    """The secret's bytes: a small regular file, not readable by everyone, of >= 16 bytes."""
    if "\0" in str(path):
        raise ConfigError(f"{key}: {clip(str(path))} holds a NUL byte")
    try:
        info = path.stat()
        data = read_bytes(path, SECRET_LIMITS).strip()
    except OSError as exc:
        raise ConfigError(f"{key}: cannot read {path}: {exc.strerror}") from None
    except InputError as exc:
        raise ConfigError(f"{key}: {path}: {exc}") from None
    if info.st_mode & stat.S_IROTH:
        raise ConfigError(f"{key}: {path} is readable by everyone; chmod 600 it")
    if len(data) < 16:
        raise ConfigError(f"{key}: {path} holds {len(data)} bytes; a fleet secret needs >= 16")
    return data


def _key_of(error: msgspec.ValidationError) -> str:
    """msgspec says `at $.flight.altitude_m`; operators know it as `flight.altitude_m`."""
    return str(error).replace(" - at `$.", " - at `").replace("`$`", "`(top level)`")


def _no_nul(paths: dict[str, Any]) -> None:
    for key, value in paths.items():
        if isinstance(value, str) and "\0" in value:
            raise ConfigError(f"{key}: {clip(value)} holds a NUL byte")


def _check_paths(cfg: AgentConfig) -> None:
    """data_dir can be a folder; a `dir` camera's folder exists."""
    folder = Path(cfg.data_dir)
    existing = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise ConfigError(f"data_dir: {clip(str(existing))} is a file, not a folder")
    if cfg.camera.reads_folder and not Path(cfg.camera.path).is_dir():
        raise ConfigError(f"camera.path: {clip(cfg.camera.path)} is not a folder "
                          "(camera.source = 'dir' takes images from an existing folder)")


def _check_quality(cfg: AgentConfig) -> None:
    """Both kinds' tables are checked, whatever the camera: the config is one document."""
    import quality

    for kind, table in cfg.quality.items():
        if kind not in ("rgb", "thermal"):
            continue
        try:
            quality.from_mapping(kind, table)
        except ValueError as exc:
            raise ConfigError(one_line(str(exc))) from None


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
    _check_camera_model(cfg)
    if (cfg.camera.source == "opencv" or cfg.camera.reads_folder) and not cfg.camera.path:
        raise ConfigError(f"camera.path: required when camera.source = {cfg.camera.source!r}"
                          + (" and camera.images = 'dir'" if cfg.camera.source == "mavlink"
                             else ""))
    from auction.registry import PLUGINS

    if cfg.auction.plugin and cfg.auction.plugin not in PLUGINS:
        raise ConfigError(f"auction.plugin: {cfg.auction.plugin!r} is not one of "
                          f"{', '.join(sorted(PLUGINS))} (or leave it empty: auction.objective)")
    if cfg.auction.auction_timeout_s <= cfg.auction.round_timeout_s:
        raise ConfigError(f"auction.auction_timeout_s: {cfg.auction.auction_timeout_s:g} s must "
                          f"exceed auction.round_timeout_s ({cfg.auction.round_timeout_s:g} s): "
                          "an auction of more than one round could never finish")
    unknown_kinds = set(cfg.quality) - {"rgb", "thermal"}
    if unknown_kinds:
        raise ConfigError(f"quality: unknown table(s) {clip(sorted(unknown_kinds))}; "
                          "use rgb or thermal")
    from agent.failsafe_rules import FAILSAFE_PARAMS

    unknown_params = [n for n in cfg.preflight.accept if n not in FAILSAFE_PARAMS]
    if unknown_params:
        raise ConfigError(f"preflight.accept: {clip(unknown_params[0])} is not a parameter the "
                          f"pre-flight judges ({', '.join(FAILSAFE_PARAMS)})")
    _check_quality(cfg)
    _check_paths(cfg)


def _finite(data: dict[str, Any]) -> None:
    key = find_non_finite(data)
    if key is not None:
        raise ConfigError(f"{clip(key)[1:-1]}: not a finite number (inf and nan are not values "
                          "a setting may take)")


def _check_camera_model(cfg: AgentConfig) -> None:
    try:
        cfg.camera_model()
    except ValueError as exc:
        text = str(exc)
        raise ConfigError(text if text.startswith("camera.") else f"camera.{text}") from None


def _with_camera_model(cfg: AgentConfig) -> AgentConfig:
    """A camera model decides the frames' kind and the sim's frame size."""
    try:
        model = cfg.camera_model()
    except ValueError:
        return cfg  # reported by _check_camera_model
    if model is None:
        return cfg
    camera = msgspec.structs.replace(cfg.camera, kind=model.kind, width=model.width_px,
                                     height=model.height_px)
    return msgspec.structs.replace(cfg, camera=camera)


def parse_config(data: dict[str, Any], *, base_dir: Path | None = None) -> AgentConfig:
    """Validate a decoded TOML document; relative paths are taken from `base_dir`."""
    _finite(data)
    try:
        cfg = msgspec.convert(data, AgentConfig)
    except msgspec.ValidationError as exc:
        raise ConfigError(one_line(_key_of(exc))) from None
    _no_nul({"fleet_secret_file": cfg.fleet_secret_file, "data_dir": cfg.data_dir,
             "camera.path": cfg.camera.path,
             "swarmlink.zenoh_config": cfg.swarmlink.get("zenoh_config")})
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
        if camera.reads_folder:
            camera = msgspec.structs.replace(camera, path=resolve(camera.path))
        cfg = msgspec.structs.replace(
            cfg, fleet_secret_file=resolve(cfg.fleet_secret_file), data_dir=resolve(cfg.data_dir),
            swarmlink=swarmlink, camera=camera,
        )
    _check_semantics(cfg)
    return _with_camera_model(cfg)


def read_toml(path: Path, content: bytes | None = None) -> dict[str, Any]:
    """A config file's TOML document within CONFIG_LIMITS (`content`: its bytes if already
    read); ConfigError names the file."""
    try:
        if content is None:
            content = read_bytes(path, CONFIG_LIMITS)
        elif len(content) > CONFIG_LIMITS.max_bytes:
            raise InputError(f"{len(content)} bytes, over the limit of {CONFIG_LIMITS.max_bytes}")
        return parse_toml(decode_text(content), CONFIG_LIMITS)
    except InputError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def load_config(path: Path, content: bytes | None = None) -> AgentConfig:
    """Read and validate an agent TOML file (`content`: its bytes, if already read)."""
    data = read_toml(path, content)
    try:
        return parse_config(data, base_dir=path.parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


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


def load_operator_config(path: Path, fleet_id: str | None = None,
                         content: bytes | None = None) -> OperatorConfig:
    """Read an operator (or agent) TOML file; `fleet_id` overrides the file's."""
    data = read_toml(path, content)
    if fleet_id is not None:
        data["fleet_id"] = fleet_id
    try:
        _finite(data)
        cfg = msgspec.convert(data, OperatorConfig)
        _no_nul({"fleet_secret_file": cfg.fleet_secret_file,
                 "swarmlink.zenoh_config": cfg.swarmlink.get("zenoh_config")})
    except msgspec.ValidationError as exc:
        raise ConfigError(f"{path}: {one_line(_key_of(exc))}") from None
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    secret = cfg.fleet_secret_file
    if secret and not os.path.isabs(secret):
        cfg = msgspec.structs.replace(cfg, fleet_secret_file=str((path.parent / secret).resolve()))
    try:
        cfg.swarmlink_config()
    except ValueError as exc:
        raise ConfigError(f"{path}: {one_line(str(exc))}") from None
    return cfg
