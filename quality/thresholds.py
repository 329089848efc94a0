"""Verdict thresholds per kind of frame, with documented defaults.

Each threshold bounds one score of `quality.assess` (`min_X` rejects a score below it,
`max_X` one above it). The agent reads them from its config tables `[quality.rgb]` and
`[quality.thermal]`; a missing key keeps its default. `pvswarm quality calibrate`
proposes values for a given camera from labelled examples.

The defaults were chosen by `quality.calibrate.propose` on generated labelled sets
(`quality.synth.dataset`, defect strengths past the guard bands), rounded, and checked
against the real frames in `data/pv-images/`: all pass, and the same frames blurred
(8 px of motion, 3–4 px of defocus) or glared in code all fail. On 500 fresh generated
frames per kind they give precision/recall 0.97/0.96 (RGB) and 0.98/0.97 (thermal). On
1000 views of generated plants rendered through 640×512 cameras (`quality.synth.viewset`)
they reject 0.8 % of the clean RGB frames and 0.2 % of the thermal ones, and catch 96 %
and 95.6 % of the degraded ones. On views shot where the example plants' coverage plans
(thermal-640, 3 cm/px) put their captures, ±1 m and the heading held or ±3°, they
reject none of 260 clean thermal frames (1.2 % before the tile-border fix of
`quality.sharpness`) and catch 97 %; `python -m bench bench_quality` prints the current
figures.
See each field's comment for what a value means.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, ClassVar, Literal, Self

Bound = Literal["min", "max"]


@dataclass(frozen=True)
class Limit:
    """One threshold: the score it bounds, which side, and the range of sane values."""

    key: str
    score: str
    bound: Bound
    lo: float
    hi: float


@dataclass(frozen=True)
class _Thresholds:
    """Shared behaviour of the per-kind threshold records."""

    KIND: ClassVar[str]
    LIMITS: ClassVar[tuple[Limit, ...]]

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> Self:
        """Defaults overridden by `values`; ValueError names the first bad key."""
        if not isinstance(values, Mapping):
            raise ValueError(f"quality.{cls.KIND}: expected a table, got {type(values).__name__}")
        known = {limit.key: limit for limit in cls.LIMITS}
        changes: dict[str, float] = {}
        for key, value in values.items():
            limit = known.get(key)
            if limit is None:
                raise ValueError(
                    f"quality.{cls.KIND}.{key}: unknown threshold "
                    f"(known: {', '.join(sorted(known))})"
                )
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(
                    f"quality.{cls.KIND}.{key}: expected a number, got {value!r}"
                )
            number = float(value)
            if not (math.isfinite(number) and limit.lo <= number <= limit.hi):
                raise ValueError(
                    f"quality.{cls.KIND}.{key}: {value!r} is outside {limit.lo:g}..{limit.hi:g}"
                )
            changes[key] = number
        result = replace(cls(), **changes)
        result.check()
        return result

    def check(self) -> None:
        """Cross-field consistency; ValueError naming the keys."""

    def as_mapping(self) -> dict[str, float]:
        return dict(asdict(self))

    def to_toml(self) -> str:
        """The thresholds as a `[quality.KIND]` TOML table."""
        lines = [f"[quality.{self.KIND}]"]
        lines += [f"{key} = {value:.6g}" for key, value in self.as_mapping().items()]
        return "\n".join(lines) + "\n"

    def violations(self, scores: Mapping[str, float]) -> list[Limit]:
        """The limits that `scores` break, in declaration order."""
        broken = []
        for limit in self.LIMITS:
            value, bound = scores[limit.score], getattr(self, limit.key)
            if (value < bound) if limit.bound == "min" else (value > bound):
                broken.append(limit)
        return broken


@dataclass(frozen=True)
class RgbThresholds(_Thresholds):
    """Limits for 8-bit colour frames."""

    KIND: ClassVar[str] = "rgb"
    LIMITS: ClassVar[tuple[Limit, ...]] = (
        Limit("min_sharpness", "sharpness", "min", 0.0, 1.0),
        Limit("max_glare_area", "glare_area", "max", 0.0, 1.0),
        Limit("max_glare_blob", "glare_blob", "max", 0.0, 1.0),
        Limit("min_brightness", "brightness", "min", 0.0, 1.0),
        Limit("max_brightness", "brightness", "max", 0.0, 1.0),
        Limit("max_clipped_high", "clipped_high", "max", 0.0, 1.0),
        Limit("max_clipped_low", "clipped_low", "max", 0.0, 1.0),
    )

    #: sharpness (1 = ideal step edges): below it a frame is blurred. On the real RGB
    #: frame (1.27 as captured) 4 px of motion at 1000 px still passes (1.00), 6 px
    #: (0.71) and 3 px of defocus (0.51) fail. Raised from 0.85 when tiles with little
    #: structure stopped voting (`quality.sharpness`): fewer tiles vote, so blur past
    #: the guard band scores a little higher; 0.875 keeps recall on generated and
    #: rendered sets at about 0.95 with false rejects at or under 1 % on 640×512 frames.
    min_sharpness: float = 0.875
    #: fraction of the frame covered by sun glare (bright blobs with a bloom)
    max_glare_area: float = 0.002
    #: fraction covered by the single largest glare blob
    max_glare_blob: float = 0.001
    #: mean luminance, 0..1 (the real RGB frame: 0.47)
    min_brightness: float = 0.2
    max_brightness: float = 0.65
    #: fraction of pixels with luminance >= 250/255 (white frames and targets: ~1 %)
    max_clipped_high: float = 0.1
    #: fraction of pixels with luminance <= 5/255
    max_clipped_low: float = 0.2

    def check(self) -> None:
        if self.min_brightness >= self.max_brightness:
            raise ValueError(
                f"quality.rgb: min_brightness {self.min_brightness:g} must be below "
                f"max_brightness {self.max_brightness:g}"
            )


@dataclass(frozen=True)
class ThermalThresholds(_Thresholds):
    """Limits for single-channel radiometric thermal frames (8- or 16-bit counts)."""

    KIND: ClassVar[str] = "thermal"
    LIMITS: ClassVar[tuple[Limit, ...]] = (
        Limit("min_sharpness", "sharpness", "min", 0.0, 1.0),
        Limit("min_dynamic_range", "dynamic_range", "min", 0.0, 1e6),
        Limit("max_clipped_high", "clipped_high", "max", 0.0, 1.0),
        Limit("max_clipped_low", "clipped_low", "max", 0.0, 1.0),
    )

    #: sharpness at 640 px (20th percentile of tiles); thermal optics are softer (the real
    #: raw frames: 0.64, 0.83; with 8 px of motion 0.20–0.36, with 4 px of defocus 0.24–0.30)
    min_sharpness: float = 0.44
    #: 1st-99th percentile span in noise sigmas; a lens cap or NUC shutter frame ~5
    min_dynamic_range: float = 12.0
    #: fraction of pixels piled up on the top count (saturated sensor)
    max_clipped_high: float = 0.02
    #: fraction piled up on the bottom count
    max_clipped_low: float = 0.02


Thresholds = RgbThresholds | ThermalThresholds


def defaults(kind: str) -> Thresholds:
    """The default thresholds of `kind` ('rgb' or 'thermal')."""
    if kind == "rgb":
        return RgbThresholds()
    if kind == "thermal":
        return ThermalThresholds()
    raise ValueError(f"kind must be 'rgb' or 'thermal', got {kind!r}")


def from_mapping(kind: str, values: Mapping[str, Any]) -> Thresholds:
    """Thresholds of `kind` from a config table (e.g. the agent's `[quality.rgb]`)."""
    if kind == "rgb":
        return RgbThresholds.from_mapping(values)
    if kind == "thermal":
        return ThermalThresholds.from_mapping(values)
    raise ValueError(f"kind must be 'rgb' or 'thermal', got {kind!r}")


def threshold_keys(kind: str) -> tuple[str, ...]:
    return tuple(f.name for f in fields(defaults(kind)))
