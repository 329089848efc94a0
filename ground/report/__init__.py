"""The mission report, built from the captures' sidecars (`ground.report.build`)."""

from ground.report.build import MissionReport, write_report
from ground.report.conditions import Conditions, conditions_from_mapping
from ground.report.coverage import CoverageResult, measure_captures

__all__ = ["Conditions", "CoverageResult", "MissionReport", "conditions_from_mapping",
           "measure_captures", "write_report"]
