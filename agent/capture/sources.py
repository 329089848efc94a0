"""Where frames come from: a simulated camera or OpenCV (a folder a camera writes to is
`agent.capture.folder_camera`, a MAVLink camera `agent.capture.mavlink_camera`).

Every source is asked for one frame per shot with `grab(shot)`; blocking work
(rendering, reading files, talking to a device) runs in the executor it is given,
never on the event loop.
"""

from __future__ import annotations

import asyncio
import json
import math
import zlib
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import structlog
from numpy.typing import NDArray

from agent.vehicle import Telemetry
from quality import Kind
from quality.synth import Defects, Glare, render, render_view
from survey.camera import CameraModel
from survey.geo import EnuFrame
from survey.projection import NADIR_DEG, Pose, ground_to_image

log = structlog.get_logger(__name__)
Frame = NDArray[np.uint8 | np.uint16]


class CameraError(RuntimeError):
    """No usable frame could be had for a shot; the message says why."""


PoseSource = Literal["telemetry", "camera"]


@dataclass(frozen=True)
class Shot:
    """What a capture is for (the waypoint, and the capture's index along a pass) and the
    pose of the exposure: position, the vehicle's attitude (compass yaw, NaN when unknown)
    and the camera's in the earth frame (pitch -90 = nadir; a NaN yaw is the vehicle's, a
    NaN roll level). `pose_source` says where the pose came from: the telemetry read at
    the trigger, or the camera's own report of the exposure (CAMERA_IMAGE_CAPTURED)."""

    waypoint_id: str
    lat: float
    lon: float
    rel_alt_m: float
    at: float
    abs_alt_m: float = math.nan
    yaw_deg: float = math.nan
    pitch_deg: float = math.nan
    roll_deg: float = math.nan
    gimbal_pitch_deg: float = NADIR_DEG
    shot: int | None = None
    gimbal_yaw_deg: float = math.nan
    gimbal_roll_deg: float = math.nan
    pose_source: PoseSource = "telemetry"

    @classmethod
    def of(cls, waypoint_id: str, t: Telemetry, at: float, *, shot: int | None = None,
           gimbal_pitch_deg: float = NADIR_DEG) -> Shot:
        """A shot at the vehicle's current telemetry: the camera's attitude is the gimbal's
        as it reports it, else `gimbal_pitch_deg` (the setpoint) at the vehicle's heading."""
        reported = math.isfinite(t.gimbal_pitch_deg)
        return cls(waypoint_id, t.lat, t.lon, t.rel_alt_m, at, t.abs_alt_m, t.heading_deg,
                   t.pitch_deg, t.roll_deg,
                   t.gimbal_pitch_deg if reported else gimbal_pitch_deg, shot,
                   t.gimbal_yaw_deg if reported else math.nan,
                   t.gimbal_roll_deg if reported else math.nan)

    @property
    def camera_yaw_deg(self) -> float:
        """The camera's compass yaw: the gimbal's, else the vehicle's."""
        return self.gimbal_yaw_deg if math.isfinite(self.gimbal_yaw_deg) else self.yaw_deg

    def pose(self, frame: EnuFrame) -> Pose | None:
        """The camera's pose in `frame` (flat ground at height 0), None without a heading."""
        yaw = self.camera_yaw_deg
        if not (math.isfinite(yaw) and math.isfinite(self.rel_alt_m)):
            return None
        east, north = frame.to_enu(np.array([[self.lon, self.lat]]))[0]
        roll = self.gimbal_roll_deg if math.isfinite(self.gimbal_roll_deg) else 0.0
        return Pose(float(east), float(north), self.rel_alt_m, yaw, self.gimbal_pitch_deg, roll)


@dataclass(frozen=True)
class Exposure:
    """What a camera gives for a shot: the pixels to score, the shot with the pose to record
    (the camera's own report of it, where it gives one) and, for a camera that writes its
    own files, the file as it wrote it (kept as is: never re-encoded)."""

    pixels: Frame
    shot: Shot
    original: Path | None = None


class Camera(Protocol):
    kind: Kind

    async def grab(self, shot: Shot) -> Exposure: ...

    async def close(self) -> None: ...


SIM_FAULT_FILE = "sim-camera.json"  # in the agent's data dir
SIM_PLANT_FILE = "sim-plant.json"  # in the agent's data dir: the tables the sim camera sees
THERMAL_GLARE_SATURATION = 0.08  # a thermal frame's "glare": sun reflection saturating pixels


def write_sim_plant(data_dir: Path, origin: tuple[float, float],
                    tables: list[list[tuple[float, float]]]) -> None:
    """Give the simulated camera of the agent using `data_dir` a plant to look at: table
    outlines as (east, north) metres around `origin` (lon, lat). Simulation only: the
    drone's camera sees the plant; the mission never carries it."""
    path = data_dir / SIM_PLANT_FILE
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"origin": list(origin),
                               "tables": [[list(p) for p in t] for t in tables]}))
    tmp.replace(path)


@dataclass(frozen=True)
class SimPlant:
    """The tables a simulated camera draws, in the ENU frame of `frame`."""

    frame: EnuFrame
    tables: tuple[NDArray[np.float64], ...]


def read_sim_plant(path: Path) -> SimPlant | None:
    """The plant file, or None when there is none; a broken one is logged and ignored."""
    try:
        doc = json.loads(path.read_text())
        frame = EnuFrame(float(doc["origin"][0]), float(doc["origin"][1]))
        tables = tuple(np.asarray(t, dtype=np.float64) for t in doc["tables"])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError, IndexError) as exc:
        log.warning("sim_plant_unreadable", path=str(path), error=str(exc))
        return None
    if any(t.ndim != 2 or t.shape[1] != 2 or len(t) < 3 for t in tables):
        log.warning("sim_plant_unreadable", path=str(path), error="a table is not N x 2")
        return None
    return SimPlant(frame, tables)


def schedule_sim_camera_fault(data_dir: Path, kind: str, from_shot: int) -> None:
    """Make the simulated camera of the agent using `data_dir` degrade its captures with
    `kind` ("blur" or "glare") from shot `from_shot` on (written atomically)."""
    path = data_dir / SIM_FAULT_FILE
    faults = json.loads(path.read_text()) if path.exists() else {}
    faults[kind] = from_shot
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(faults))
    tmp.replace(path)


class SimCamera:
    """Renders a synthetic PV frame for each shot. With a plant file (`SIM_PLANT_FILE`,
    written by the fleet simulation) and a camera model, it draws what the camera sees of
    the plant's real tables at the shot's pose (`quality.synth.render_view` through the
    ground-to-image homography, `survey.projection`): a frame shot off the line shows the
    tables off, so coverage and quality are judged on the same frame. Otherwise it draws a
    random plant view from the waypoint, the shot count and the camera's `viewpoint`.
    Either way the frame's own randomness (noise) depends on the viewpoint (its drone):
    one drone's unlucky frame is not every drone's.

    Defects come from a JSON fault file the fleet simulation writes, read at each shot:
    {"blur": N} for motion blur and {"glare": N} for sun glare on the panels (a thermal
    camera: reflections saturating part of the frame), each from the N-th shot of this
    camera on (N = 0: at once).
    """

    def __init__(self, kind: Kind, width: int, height: int, executor: Executor,
                 *, fault_file: Path | None = None, viewpoint: str = "",
                 model: CameraModel | None = None, plant_file: Path | None = None) -> None:
        self.kind = kind
        self._viewpoint = viewpoint
        self.width, self.height = width, height
        self._executor = executor
        self._fault_file = fault_file
        self._model = model
        self._plant_file = plant_file
        self._plant: tuple[float, SimPlant | None] | None = None
        self._shots = 0

    def _defects(self, shots: int) -> Defects:
        """The defects of the shot after `shots` earlier ones (reads the fault file: blocking)."""
        faults: dict[str, Any] = {}
        if self._fault_file is not None and self._fault_file.exists():
            try:
                faults = json.loads(self._fault_file.read_text())
            except (OSError, ValueError) as exc:
                log.warning("sim_camera_fault_file_unreadable", error=str(exc))

        def active(kind: str) -> bool:
            start = faults.get(kind)
            return isinstance(start, int) and not isinstance(start, bool) and shots >= start

        motion = 16.0 if active("blur") else 0.0
        if self.kind == "thermal":
            saturated = THERMAL_GLARE_SATURATION if active("glare") else 0.0
            return Defects(motion_px=motion, motion_angle_deg=25.0, saturated=saturated)
        glare = (Glare(x=0.45, y=0.5, radius=0.045, intensity=4.0),) if active("glare") else ()
        return Defects(motion_px=motion, motion_angle_deg=25.0, glare=glare)

    def _current_plant(self) -> SimPlant | None:
        """The plant file's tables, read again only when the file changes (blocking)."""
        if self._plant_file is None:
            return None
        try:
            stamp = self._plant_file.stat().st_mtime
        except OSError:
            return None
        if self._plant is None or self._plant[0] != stamp:
            self._plant = (stamp, read_sim_plant(self._plant_file))
        return self._plant[1]

    def _view(self, shot: Shot, defects: Defects, seed: int) -> Frame | None:
        """What the camera sees of the plant at the shot's pose, or None without a plant,
        a camera model or a pose (blocking)."""
        plant = self._current_plant()
        if plant is None or self._model is None:
            return None
        pose = shot.pose(plant.frame)
        if pose is None or pose.up_m <= 0:
            return None
        model = self._model
        try:
            frame: Frame = render_view(ground_to_image(model, pose),
                                       (model.width_px, model.height_px), plant.tables,
                                       self.kind, defects, seed=seed)
        except ValueError as exc:
            raise CameraError(f"sim camera: {exc}") from None
        return frame

    async def grab(self, shot: Shot) -> Exposure:
        earlier = self._shots
        self._shots += 1
        seed = zlib.crc32(f"{self._viewpoint}/{shot.waypoint_id}".encode()) ^ self._shots

        def shoot() -> Frame:
            defects = self._defects(earlier)
            seen = self._view(shot, defects, seed)
            if seen is not None:
                return seen
            return render(self.kind, self.width, self.height, seed=seed, defects=defects)

        frame: Frame = await asyncio.get_running_loop().run_in_executor(self._executor, shoot)
        return Exposure(frame, shot)

    async def close(self) -> None:
        return None


class OpenCVCamera:
    """A V4L2 device (index or /dev/videoN) or a stream URL opened with OpenCV."""

    def __init__(self, kind: Kind, source: str, executor: Executor) -> None:
        self.kind = kind
        self.source = source
        self._executor = executor
        self._capture: Any = None

    def _open(self) -> Any:
        import cv2

        target: int | str = int(self.source) if self.source.isdigit() else self.source
        capture = cv2.VideoCapture(target)
        if not capture.isOpened():
            raise CameraError(f"cannot open camera {self.source!r}")
        return capture

    def _read(self) -> Frame:
        import cv2

        if self._capture is None:
            self._capture = self._open()
        ok, frame = self._capture.read()
        if not ok or frame is None:
            self._capture.release()
            self._capture = None
            raise CameraError(f"camera {self.source!r} returned no frame")
        if self.kind == "rgb" and frame.ndim == 3:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        return np.asarray(frame)

    async def grab(self, shot: Shot) -> Exposure:
        frame = await asyncio.get_running_loop().run_in_executor(self._executor, self._read)
        return Exposure(frame, shot)

    async def close(self) -> None:
        if self._capture is not None:
            capture, self._capture = self._capture, None
            await asyncio.get_running_loop().run_in_executor(self._executor, capture.release)
