"""The inspection conditions a thermal report must state (IEC TS 62446-3): irradiance in the
module plane, ambient temperature and wind, as recorded for the mission. Below 600 W/m² the
thermal results do not meet the standard, and the report says so."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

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
