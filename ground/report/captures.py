"""The captures of a mission as the report sees them: every sidecar under a folder (a
drone's capture store, or the folders collected from several drones), read with the
sidecar contract, each paired with its frame file. What cannot be used is a `Problem`
naming the file and the reason, and the report goes on without it."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from agent.capture.sidecar import Sidecar, SidecarError, read_sidecar

SIDECAR_SUFFIX = ".json"


@dataclass(frozen=True)
class Problem:
    """A file the report could not use (or used only in part), and why."""

    file: str
    reason: str

    def to_dict(self) -> dict[str, str]:
        return {"file": self.file, "reason": self.reason}


@dataclass(frozen=True)
class Capture:
    """One readable sidecar and its frame (None when the frame file is missing)."""

    sidecar: Sidecar
    sidecar_path: Path
    frame_path: Path | None

    @property
    def usable(self) -> bool:
        """Counted by the report: the frame is there."""
        return self.frame_path is not None


@dataclass
class CaptureSet:
    """The captures in capture order (time, then id), and the problems met reading them."""

    captures: list[Capture] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)

    @property
    def usable(self) -> list[Capture]:
        return [c for c in self.captures if c.usable]

    @property
    def accepted(self) -> list[Capture]:
        return [c for c in self.usable if c.sidecar.ok]

    def by_drone(self, captures: Iterable[Capture] | None = None) -> dict[str, list[Capture]]:
        """Captures grouped by drone, each group in capture order."""
        groups: dict[str, list[Capture]] = {}
        for capture in self.captures if captures is None else captures:
            groups.setdefault(capture.sidecar.drone_id, []).append(capture)
        return groups


def _sidecar_files(root: Path, skip: Path | None) -> list[Path]:
    found = []
    for path in sorted(root.rglob(f"*{SIDECAR_SUFFIX}")):
        if path.name.startswith(".") or not path.is_file():
            continue
        if skip is not None and path.resolve().is_relative_to(skip):
            continue
        found.append(path)
    return found


def load_captures(root: Path, *, skip: Path | None = None) -> CaptureSet:
    """Every sidecar under `root`, not under `skip` (the report's own folder, when it lies
    inside `root`)."""
    result = CaptureSet()
    if not root.is_dir():
        result.problems.append(Problem(str(root), "not a folder of captures"))
        return result
    seen: dict[str, Path] = {}
    inside = skip is not None and skip.resolve() != root.resolve() \
        and skip.resolve().is_relative_to(root.resolve())
    for path in _sidecar_files(root, skip.resolve() if skip is not None and inside else None):
        name = str(path.relative_to(root))
        try:
            sidecar = read_sidecar(path)
        except SidecarError as exc:
            result.problems.append(Problem(name, str(exc).removeprefix(f"{path}: ")))
            continue
        if sidecar.capture_id in seen:
            result.problems.append(Problem(name, f"capture {sidecar.capture_id} already read "
                                                 f"from {seen[sidecar.capture_id]}: left out"))
            continue
        seen[sidecar.capture_id] = path.relative_to(root)
        frame = path.parent / sidecar.file
        present = frame.is_file()
        if not present:
            result.problems.append(Problem(name, f"frame file {sidecar.file} is missing: the "
                                                 "capture is not counted"))
        result.captures.append(Capture(sidecar, path, frame if present else None))
    result.captures.sort(key=lambda c: (c.sidecar.at, c.sidecar.capture_id))
    return result
