"""The verdict on one capture: accepted or not, the scores, and why not."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from quality.frames import Kind


@dataclass(frozen=True)
class QualityReport:
    """`ok` is True when no threshold is violated; `reasons` says which ones are, in words
    an operator can act on (e.g. "motion blur: sharpness 0.62 < 0.85")."""

    ok: bool
    kind: Kind
    scores: dict[str, float] = field(default_factory=dict)
    reasons: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready form: ok, kind, scores, reasons."""
        return {"ok": self.ok, "kind": self.kind, "scores": dict(self.scores),
                "reasons": list(self.reasons)}
