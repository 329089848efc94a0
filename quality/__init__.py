"""Onboard capture scoring: blur, glare and exposure for RGB and radiometric thermal frames.

`assess(frame, kind, thresholds=None) -> QualityReport` is the entry point. The
thresholds per kind are `RgbThresholds` / `ThermalThresholds` (documented defaults,
`from_mapping` for config tables). Image files are read by `quality.io`; synthetic
captures with controllable defects come from `quality.synth`.
"""

from quality.frames import KINDS, Kind
from quality.report import QualityReport
from quality.thresholds import (
    RgbThresholds,
    ThermalThresholds,
    Thresholds,
    defaults,
    from_mapping,
)
from quality.verdict import assess, scores_of

__all__ = [
    "KINDS",
    "Kind",
    "QualityReport",
    "RgbThresholds",
    "ThermalThresholds",
    "Thresholds",
    "assess",
    "defaults",
    "from_mapping",
    "scores_of",
]
