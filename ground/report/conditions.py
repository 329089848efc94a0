"""The inspection conditions a thermal report must state (IEC TS 62446-3): irradiance in the
module plane, ambient temperature and wind, as recorded for the mission. Below 600 W/m² the
thermal results do not meet the standard, and the report says so."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from agent.capture.store import MISSION_FILE
from agent.kb.conditions import CONDITION_LIMITS as LIMITS
from agent.kb.conditions import MIN_IRRADIANCE_W_M2, SiteConditions

UNITS = {"irradiance_w_m2": "W/m²", "ambient_temp_c": "°C", "wind_m_s": "m/s"}
LABELS = {"irradiance_w_m2": "irradiance", "ambient_temp_c": "ambient temperature",
          "wind_m_s": "wind"}


@dataclass(frozen=True)
class Conditions:
    """What was measured on site; None where it was not recorded."""

    irradiance_w_m2: float | None = None
    ambient_temp_c: float | None = None
    wind_m_s: float | None = None

    def __post_init__(self) -> None:
        for key, (low, high) in LIMITS.items():
            value = getattr(self, key)
            if value is None:
                continue
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not math.isfinite(value) or not low <= value <= high):
                raise ValueError(f"{key}: {value!r} is not a number in {low:g}..{high:g}")

    @classmethod
    def of_mission(cls, site: SiteConditions | None) -> Conditions | None:
        """The conditions a mission spec carries (None when it carries none)."""
        if site is None:
            return None
        return cls(site.irradiance_w_m2, site.ambient_temp_c, site.wind_m_s)

    def overridden_by(self, given: Conditions | None) -> Conditions:
        """These conditions with every value `given` records in their place."""
        if given is None:
            return self
        return replace(self, **{k: v for k, v in given.to_dict().items() if v is not None})

    def to_dict(self) -> dict[str, float | None]:
        return {key: getattr(self, key) for key in LIMITS}

    def lines(self) -> list[str]:
        """One line per condition, 'not recorded' where missing."""
        out = []
        for key, label in LABELS.items():
            value = getattr(self, key)
            shown = "not recorded" if value is None else f"{value:g} {UNITS[key]}"
            out.append(f"{label}: {shown}")
        return out

    def warnings(self, thermal: bool) -> list[str]:
        """The IEC TS 62446-3 warning for a thermal mission flown in too little sun."""
        if not thermal:
            return []
        if self.irradiance_w_m2 is None:
            return ["irradiance not recorded: thermal results cannot be shown to meet "
                    "IEC TS 62446-3 (at least 600 W/m² on site)"]
        if self.irradiance_w_m2 < MIN_IRRADIANCE_W_M2:
            return [f"irradiance {self.irradiance_w_m2:g} W/m² is below "
                    f"{MIN_IRRADIANCE_W_M2:g} W/m²: thermal results do not meet "
                    "IEC TS 62446-3"]
        return []


def conditions_from_mapping(doc: Mapping[str, Any]) -> Conditions:
    """Conditions from a mission spec's table; ValueError names the key that is wrong."""
    unknown = sorted(set(doc) - set(LIMITS))
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown condition (expected {', '.join(LIMITS)})")
    return Conditions(**{key: doc.get(key) for key in LIMITS})


def mission_conditions(root: Path) -> tuple[Conditions | None, list[tuple[str, str]]]:
    """The site conditions the missions under `root` were started with (their
    `agent.capture.store.MISSION_FILE`), and (file, reason) for each file that cannot be
    used. Missions with different conditions give none (the report cannot tell which)."""
    found: set[Conditions] = set()
    problems = []
    for path in sorted(root.rglob(MISSION_FILE)):
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            table = doc.get("conditions") if isinstance(doc, dict) else None
            if table is not None:
                if not isinstance(table, dict):
                    raise ValueError("conditions is not an object")
                found.add(conditions_from_mapping(table))
        except (OSError, ValueError) as exc:
            problems.append((str(path), f"mission record unreadable: {exc}"))
    if len(found) > 1:
        problems.append((str(root), "the missions were started with different conditions; "
                                    "give them with the report"))
    return (next(iter(found)) if len(found) == 1 else None), problems
