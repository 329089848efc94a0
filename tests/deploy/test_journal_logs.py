"""Log lines as journald receives them from the agent's stderr under systemd."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.support import REPO_ROOT

CHILD = """
import os, sys
import structlog
from agent.logs import configure_logging
if sys.argv[1] == "journal":
    st = os.fstat(2)
    os.environ["JOURNAL_STREAM"] = f"{st.st_dev}:{st.st_ino}"  # what systemd sets
elif sys.argv[1] == "stale":
    os.environ["JOURNAL_STREAM"] = "1:2"  # inherited, but stderr is no longer the journal
configure_logging("auto", "DEBUG")
structlog.contextvars.bind_contextvars(drone_id="d1")
log = structlog.get_logger()
log.info("auction.started", auction_id="d1-17", waypoint="row-12")
log.warning("capture.rejected", waypoint="row-12", reasons=["blur"])
log.error("autopilot.lost")
log.debug("tick")
"""


def run_child(mode: str) -> list[str]:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, mode], cwd=REPO_ROOT, check=True,
        capture_output=True, text=True,
    )
    return proc.stderr.splitlines()


def test_under_systemd_lines_carry_their_priority_and_json_fields() -> None:
    lines = run_child("journal")
    assert [line[:3] for line in lines] == ["<6>", "<4>", "<3>", "<7>"]
    first = json.loads(lines[0][3:])
    assert first["event"] == "auction.started"
    assert (first["drone_id"], first["auction_id"], first["waypoint"]) == ("d1", "d1-17", "row-12")
    assert first["level"] == "info"
    assert json.loads(lines[1][3:])["reasons"] == ["blur"]


def test_plain_json_when_stderr_is_not_the_journal() -> None:
    for mode in ("pipe", "stale"):
        lines = run_child(mode)
        assert len(lines) == 4
        records = [json.loads(line) for line in lines]
        assert records[0]["drone_id"] == "d1"
        assert records[2]["level"] == "error"
