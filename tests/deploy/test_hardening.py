"""The real unit under a real systemd: MAVSDK, Zenoh and OpenCV survive its sandbox, and its
watchdog restarts a process whose event loop is blocked.

install.sh stages pvswarm onto a throw-away copy of this machine's root (an overlay whose
changes live in a tmpfs), systemd-nspawn boots it with a private network (loopback only),
and systemd runs pvswarm-agent.service with a drop-in that swaps `pvswarm agent` for
tests/deploy/hardening_probe.py and shortens WatchdogSec/RestartSec. Every other setting,
sandbox included, is the unit's own.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.deploy.conftest import InstallRunner
from tests.support import REPO_ROOT

NSPAWN = shutil.which("systemd-nspawn")
HOMES = ("/home/", "/root/", "/run/user/")

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(os.geteuid() != 0, reason="booting a container needs root"),
    pytest.mark.skipif(
        NSPAWN is None, reason="systemd-nspawn is not installed (apt-get install systemd-container)"
    ),
]


@dataclass
class Image:
    root: Path
    upper: Path


def mount(*args: str) -> None:
    subprocess.run(["mount", *args], check=True, capture_output=True, text=True)


@pytest.fixture
def image(tmp_path: Path) -> Iterator[Image]:
    """This machine's root file system, writable, with every change thrown away afterwards."""
    layers, root = tmp_path / "layers", tmp_path / "root"
    layers.mkdir()
    root.mkdir()
    try:
        mount("-t", "tmpfs", "-o", "size=2G,mode=0755", "tmpfs", str(layers))
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"cannot mount a tmpfs here: {exc.stderr.strip()}")
    try:
        (layers / "upper").mkdir()
        (layers / "work").mkdir()
        try:
            mount("-t", "overlay", "overlay", "-o",
                  f"lowerdir=/,upperdir={layers}/upper,workdir={layers}/work", str(root))
        except subprocess.CalledProcessError as exc:
            pytest.skip(f"cannot mount an overlay of / here: {exc.stderr.strip()}")
        try:
            yield Image(root=root, upper=layers / "upper")
        finally:
            subprocess.run(["umount", "-l", str(root)], check=False)
    finally:
        subprocess.run(["umount", "-l", str(layers)], check=False)


def visible_paths() -> list[Path]:
    """What the probe needs from this machine: the checkout, its venv and interpreter."""
    paths = {REPO_ROOT, Path(sys.prefix), Path(sys.base_prefix),
             Path(os.path.realpath(sys.executable)).parent.parent}
    return sorted(paths)


def probe_drop_in() -> str:
    lines = [
        "[Unit]",
        "StartLimitBurst=3",
        "StartLimitAction=exit",
        "[Service]",
        "ExecStart=",
        f"ExecStart={sys.executable} {REPO_ROOT}/tests/deploy/hardening_probe.py",
        f"Environment=PYTHONPATH={REPO_ROOT} PYTHONFAULTHANDLER=1",
        "WatchdogSec=3s",
        "RestartSec=1s",
    ]
    hidden = [p for p in visible_paths() if str(p).startswith(HOMES)]
    if hidden:
        # This machine's Python lives under a home directory; a drone's is /usr/bin/python3.
        lines.append("ProtectHome=tmpfs")
        lines += [f"BindReadOnlyPaths={p}" for p in hidden]
    return "\n".join(lines) + "\n"


PROBE_TARGET = """[Unit]
Description=pvswarm hardening probe
Wants=pvswarm-agent.service probe-done.path
After=pvswarm-agent.service
AllowIsolate=yes
"""
PROBE_DONE_PATH = "[Path]\nPathExists=/var/lib/pvswarm/probe-done\n"
PROBE_DONE_SERVICE = """[Unit]
SuccessAction=exit
[Service]
Type=oneshot
ExecStart=/bin/sleep 1
"""


def ids(root: Path, db: str, name: str) -> int:
    for line in (root / "etc" / db).read_text().splitlines():
        fields = line.split(":")
        if fields[0] == name:
            return int(fields[2])
    raise AssertionError(f"{name} not in {db}")


def test_agent_runtime_survives_the_sandbox_and_the_watchdog_restarts_a_blocked_loop(
    image: Image, run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    root = image.root
    run_install("--root", root, "--wheel", pvswarm_wheel, "--drone-id", "probe")
    units = root / "etc/systemd/system"
    (units / "pvswarm-agent.service.d").mkdir(parents=True, exist_ok=True)
    (units / "pvswarm-agent.service.d/probe.conf").write_text(probe_drop_in())
    (units / "probe.target").write_text(PROBE_TARGET)
    (units / "probe-done.path").write_text(PROBE_DONE_PATH)
    (units / "probe-done.service").write_text(PROBE_DONE_SERVICE)
    (root / "var/log/journal").mkdir(parents=True, exist_ok=True)

    assert NSPAWN is not None
    binds = [f"--bind-ro={p}" for p in visible_paths()]
    boot = subprocess.run(
        [NSPAWN, "--quiet", f"--directory={root}", "--private-network", "--register=no",
         "--keep-unit", "--link-journal=no",
         # nspawn's own container filter forbids mlock(); a host has no such outer filter.
         "--system-call-filter=@memlock", *binds,
         "--boot", "--", "systemd.unit=probe.target", "systemd.log_color=0"],
        check=False, capture_output=True, text=True, timeout=240,
    )
    journals = list((image.upper / "var/log/journal").glob("*"))
    journal = ""
    if journals:
        journal = subprocess.run(
            ["journalctl", f"--directory={journals[0]}", "--unit=pvswarm-agent.service",
             "--no-pager", "--output=short-monotonic"],
            check=False, capture_output=True, text=True,
        ).stdout
    context = f"nspawn exit {boot.returncode}\n{boot.stderr[-3000:]}\njournal:\n{journal[-6000:]}"
    results_file = image.upper / "var/lib/pvswarm/probe.json"
    assert results_file.exists(), context
    results = json.loads(results_file.read_text())
    assert boot.returncode == 0, context

    for check in ("mavsdk", "zenoh", "opencv", "sqlite"):
        assert not results[check].startswith("FAILED"), results[check]
    assert results["sqlite"] == "journal_mode wal"
    sandbox = results["sandbox"]
    assert "/opt/pvswarm-probe-write Read-only file system" in sandbox
    assert "/etc/pvswarm/probe-write WRITABLE" not in sandbox
    assert "/home visible entries 0" in sandbox or "/home Permission denied" in sandbox
    assert "AF_PACKET Address family not supported by protocol" in sandbox
    assert "W+X mmap Operation not permitted" in sandbox  # MemoryDenyWriteExecute is on
    assert "sched_setaffinity Operation not permitted" in sandbox  # the syscall filter is on
    uid = ids(root, "passwd", "pvswarm")
    dialout, video = ids(root, "group", "dialout"), ids(root, "group", "video")
    assert f"uid {uid} " in sandbox
    assert str(dialout) in sandbox.split("groups")[1] and str(video) in sandbox

    assert results["watchdog_interval"] == 3.0
    assert results["second_run"]["pid"] != results["first_pid"]
    assert "Watchdog timeout" in journal, context
    assert "Failed with result 'watchdog'" in journal
    assert "Scheduled restart job" in journal
    # Type=notify: systemd logs "Started" only once it has READY=1; once per run.
    assert journal.count("Started pvswarm-agent.service") == 2, context
    assert "pvswarm-agent.service: Deactivated successfully" in journal
