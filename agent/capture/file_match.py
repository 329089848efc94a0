"""Which of a camera's files belongs to which trigger, by time (sans-IO).

A camera that writes its own files (to a folder the agent reads: a USB or network share, a
synced card) is matched to the agent's triggers by when each file was taken: the file taken
closest to a trigger, within `window_s` of it, is that trigger's. A file nobody can claim
(taken more than the window before every trigger still waiting, and before now) matches
no trigger: it is reported once, so the crew sees it in the log, and never used. Files
present before the camera was opened are never used.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class CameraFile:
    """A file of the camera's folder and when it was taken (epoch seconds)."""

    name: str
    taken_at: float


class FileMatcher:
    """Pairs triggers (their times) with the camera's new files (see the module docstring)."""

    def __init__(self, window_s: float, known: Iterable[str] = ()) -> None:
        self.window_s = window_s
        self._done: set[str] = set(known)
        self._candidates: dict[str, CameraFile] = {}
        self._pending: list[float] = []

    def add_trigger(self, at: float) -> None:
        self._pending.append(at)

    def remove_trigger(self, at: float) -> None:
        if at in self._pending:
            self._pending.remove(at)

    def offer(self, files: Iterable[CameraFile], now: float) -> list[CameraFile]:
        """Take note of the folder's files; returns those newly found to match no trigger."""
        for f in files:
            if f.name not in self._done:
                self._candidates[f.name] = f
        horizon = min([*self._pending, now]) - self.window_s
        unmatched = [f for f in self._candidates.values() if f.taken_at < horizon]
        for f in unmatched:
            del self._candidates[f.name]
            self._done.add(f.name)
        return sorted(unmatched, key=lambda f: f.taken_at)

    def claim(self, at: float) -> CameraFile | None:
        """The file taken closest to the trigger at `at`, within the window, now used."""
        near = [f for f in self._candidates.values() if abs(f.taken_at - at) <= self.window_s]
        if not near:
            return None
        best = min(near, key=lambda f: (abs(f.taken_at - at), f.name))
        del self._candidates[best.name]
        self._done.add(best.name)
        return best
