"""A plan file read on the command line (`mission start`, `sim`, `auction run`): every item
not flown as written listed on stderr, and a plan with refused items stopped unless the
operator leaves them out (`--skip-refused`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

SKIP_HINT = " (--skip-refused leaves them out)"


def reviewed_plan(path: Path, *, skip_refused: bool) -> Any:
    """The plan's work (`ground.mission_plan.MissionPlan`); PlanError naming the file when it
    cannot be read, or has refused items and `skip_refused` is not set."""
    from ground.mission_plan import read_mission_plan
    from ground.plan_file import PlanError, flyable, plan_notes

    work = read_mission_plan(path)
    for line in plan_notes(work.notes):
        print(f"plan: {line}", file=sys.stderr)
    try:
        return flyable(work, skip_refused=skip_refused)
    except PlanError as exc:
        raise PlanError(f"{path}: {exc}{'' if skip_refused else SKIP_HINT}") from None
