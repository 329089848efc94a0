"""exiftool as the independent reader of frame metadata: one call for a batch of files."""

from __future__ import annotations

import json
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

EXIFTOOL_TIMEOUT_S = 60


def read_tags(paths: Sequence[Path]) -> dict[str, dict[str, Any]]:
    """File name → its tags (numeric values, group-1 names such as `GPS:GPSLatitude`)."""
    tool = shutil.which("exiftool")
    if tool is None:
        pytest.skip("exiftool is not installed (tests/system-deps.sh installs it)")
    done = subprocess.run([tool, "-json", "-n", "-G1", *map(str, paths)], capture_output=True,
                          text=True, timeout=EXIFTOOL_TIMEOUT_S, check=True)
    return {Path(entry["SourceFile"]).name: entry for entry in json.loads(done.stdout)}
