"""The site conditions an operator records with a mission (IEC TS 62446-3 wants them in a
thermal report): irradiance in the module plane, ambient temperature and wind speed, each
None when not measured. They travel in the mission spec (`MissionSpec.conditions`) so that
every drone's knowledge base, and the report built from it, holds them."""

from __future__ import annotations

from typing import Annotated

import msgspec

Irradiance = Annotated[float, msgspec.Meta(ge=0.0, le=1500.0)]
AmbientTemp = Annotated[float, msgspec.Meta(ge=-50.0, le=70.0)]
Wind = Annotated[float, msgspec.Meta(ge=0.0, le=60.0)]
MIN_IRRADIANCE_W_M2 = 600.0
"""IEC TS 62446-3: the least irradiance at which a thermographic inspection is valid."""


def _range(annotated: object) -> tuple[float, float]:
    info = msgspec.inspect.type_info(annotated)
    assert isinstance(info, msgspec.inspect.FloatType)
    assert info.ge is not None and info.le is not None
    return float(info.ge), float(info.le)


CONDITION_LIMITS = {"irradiance_w_m2": _range(Irradiance),
                    "ambient_temp_c": _range(AmbientTemp), "wind_m_s": _range(Wind)}
"""The plausible range of each condition (a value outside is a typing error)."""


class SiteConditions(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What was measured on site when the mission started; None where it was not."""

    irradiance_w_m2: Irradiance | None = None
    ambient_temp_c: AmbientTemp | None = None
    wind_m_s: Wind | None = None

    @property
    def recorded(self) -> bool:
        return any(v is not None for v in (self.irradiance_w_m2, self.ambient_temp_c,
                                           self.wind_m_s))

    @property
    def too_dark_for_thermal(self) -> bool:
        """Below IEC TS 62446-3's irradiance (known to be)."""
        return self.irradiance_w_m2 is not None and self.irradiance_w_m2 < MIN_IRRADIANCE_W_M2
