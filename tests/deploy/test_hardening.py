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
TMPS = ("/tmp/", "/var/tmp/")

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


def probe_drop_in(mode: str = "") -> str:
    lines = [
        "[Unit]",
        "StartLimitBurst=3",
        "StartLimitAction=exit",
        "[Service]",
        "ExecStart=",
        f"ExecStart={sys.executable} {REPO_ROOT}/tests/deploy/hardening_probe.py",
        f"Environment=PYTHONPATH={REPO_ROOT} PROBE_MODE={mode}",
        "WatchdogSec=3s",
        "RestartSec=1s",
    ]
    under_home = [p for p in visible_paths() if str(p).startswith(HOMES)]
    if under_home:
        # This machine's Python lives under a home directory; a drone's is /usr/bin/python3.
        lines.append("ProtectHome=tmpfs")
    under_tmp = [p for p in visible_paths() if str(p).startswith(TMPS)]
    # A checkout under /tmp is hidden by the unit's PrivateTmp=; bind it back, read-only.
    lines += [f"BindReadOnlyPaths={p}" for p in [*under_home, *under_tmp]]
    return "\n".join(lines) + "\n"


PROBE_TARGET = """[Unit]
Description=pvswarm hardening probe
Wants=pvswarm-agent.service probe-done.path
After=pvswarm-agent.service
AllowIsolate=yes
"""
PROBE_DONE_PATH = "[Path]\nPathExists={marker}\n"
PROBE_DONE_SERVICE = """[Unit]
SuccessAction=exit
[Service]
Type=oneshot
ExecStart=/bin/sleep 1
"""


@dataclass
class Boot:
    returncode: int
    stderr: str
    journal: str

    def context(self) -> str:
        return (f"nspawn exit {self.returncode}\n{self.stderr[-3000:]}\n"
                f"journal:\n{self.journal[-8000:]}")


def boot(image: Image, target: str, marker: str, extra_binds: list[Path]) -> Boot:
    """Boot the image into `target` until `marker` exists (then systemd exits), or time out."""
    units = image.root / "etc/systemd/system"
    units.mkdir(parents=True, exist_ok=True)
    (units / "probe-done.path").write_text(PROBE_DONE_PATH.format(marker=marker))
    (units / "probe-done.service").write_text(PROBE_DONE_SERVICE)
    (image.root / "var/log/journal").mkdir(parents=True, exist_ok=True)
    assert NSPAWN is not None
    binds = [f"--bind-ro={p}" for p in [*visible_paths(), *extra_binds]]
    proc = subprocess.run(
        [NSPAWN, "--quiet", f"--directory={image.root}", "--private-network", "--register=no",
         "--keep-unit", "--link-journal=no",
         # nspawn's own container filter forbids mlock(); a host has no such outer filter.
         "--system-call-filter=@memlock", *binds,
         "--boot", "--", f"systemd.unit={target}", "systemd.log_color=0"],
        check=False, capture_output=True, text=True, timeout=300,
    )
    journal = ""
    journals = list((image.upper / "var/log/journal").glob("*"))
    if journals:
        journal = subprocess.run(
            ["journalctl", f"--directory={journals[0]}", "--no-pager", "--output=short-monotonic"],
            check=False, capture_output=True, text=True,
        ).stdout
    return Boot(proc.returncode, proc.stderr, journal)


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
    booted = boot(image, "probe.target", "/var/lib/pvswarm/probe-done", [])
    journal = "\n".join(line for line in booted.journal.splitlines() if "pvswarm-agent" in line)
    context = booted.context()
    results_file = image.upper / "var/lib/pvswarm/probe.json"
    assert results_file.exists(), context
    results = json.loads(results_file.read_text())
    assert booted.returncode == 0, context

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


OPERATOR = """#!/bin/bash
# What an operator does on a fresh Debian machine, following the README.
set -u
report=/var/lib/install-report.txt
install=(bash {install_sh} --wheel {wheel} --drone-id d7 --fleet-id plant-a)
"${{install[@]}}" >/var/lib/install-1.log 2>&1; echo "first=$?" >"$report"
pid1=$(systemctl show -p MainPID --value pvswarm-agent)
"${{install[@]}}" >/var/lib/install-2.log 2>&1; echo "second=$?" >>"$report"
pid2=$(systemctl show -p MainPID --value pvswarm-agent)
{{
  echo "active=$(systemctl is-active pvswarm-agent)"
  echo "enabled=$(systemctl is-enabled pvswarm-agent)"
  echo "same_pid=$([[ $pid1 == "$pid2" && $pid1 != 0 ]] && echo yes || echo no)"
  echo "status=$(systemctl show -p StatusText --value pvswarm-agent)"
  echo "user=$(id -nG pvswarm)"
  stat -c 'file=%n %U:%G %a' /etc/pvswarm/fleet.key /etc/pvswarm/agent.toml /var/lib/pvswarm
}} >>"$report"
systemctl stop pvswarm-agent
echo "after_stop=$(systemctl is-active pvswarm-agent)" >>"$report"
stopped=/var/lib/pvswarm/steady-stopped
echo "stopped_cleanly=$([[ -f $stopped ]] && echo yes || echo no)" >>"$report"
bash {install_sh} --uninstall >>/var/lib/install-2.log 2>&1; echo "uninstall=$?" >>"$report"
{{
  echo "unit_after_uninstall=$(systemctl cat pvswarm-agent >/dev/null 2>&1 && echo yes || echo no)"
  echo "opt_after_uninstall=$([[ -e /opt/pvswarm ]] && echo yes || echo no)"
  echo "config_after_uninstall=$([[ -f /etc/pvswarm/agent.toml ]] && echo yes || echo no)"
  echo "user_after_uninstall=$(id -u pvswarm >/dev/null 2>&1 && echo yes || echo no)"
}} >>"$report"
bash {install_sh} --uninstall --purge >>/var/lib/install-2.log 2>&1; echo "purge=$?" >>"$report"
{{
  echo "config_after_purge=$([[ -e /etc/pvswarm ]] && echo yes || echo no)"
  echo "user_after_purge=$(id -u pvswarm >/dev/null 2>&1 && echo yes || echo no)"
}} >>"$report"
touch /var/lib/install-done
"""
OPERATOR_SERVICE = """[Unit]
Description=operator runs install.sh
[Service]
Type=oneshot
Environment=PYTHONPATH={deps} PIP_NO_INDEX=1 PIP_DISABLE_PIP_VERSION_CHECK=1 HOME=/root
ExecStart=/bin/bash /usr/local/sbin/operator.sh
"""
OPERATOR_TARGET = """[Unit]
Description=an operator installs pvswarm
Wants=operator.service probe-done.path
AllowIsolate=yes
"""


def test_install_on_a_live_system_starts_a_ready_service_reruns_without_restart_and_uninstalls(
    image: Image, pvswarm_wheel: Path, dependency_path: Path
) -> None:
    """install.sh as root on a running systemd: user, files, enable, start, READY, STOPPING,
    then --uninstall (keeps config and user) and --purge."""
    root = image.root
    units = root / "etc/systemd/system"
    (units / "pvswarm-agent.service.d").mkdir(parents=True)
    (units / "pvswarm-agent.service.d/probe.conf").write_text(probe_drop_in("steady"))
    (units / "operator.service").write_text(OPERATOR_SERVICE.format(deps=dependency_path))
    (units / "operator.target").write_text(OPERATOR_TARGET)
    script = root / "usr/local/sbin/operator.sh"
    script.parent.mkdir(parents=True, exist_ok=True)
    script.write_text(OPERATOR.format(install_sh=REPO_ROOT / "deploy/install.sh",
                                      wheel=pvswarm_wheel))
    booted = boot(image, "operator.target", "/var/lib/install-done",
                  [dependency_path, pvswarm_wheel.parent])
    report_file = image.upper / "var/lib/install-report.txt"
    assert report_file.exists(), booted.context()
    report = report_file.read_text()
    logs = "\n".join((image.upper / f"var/lib/install-{i}.log").read_text() for i in (1, 2))
    context = f"{report}\n{logs}\n{booted.context()}"
    assert booted.returncode == 0, context
    lines = dict(line.split("=", 1) for line in report.splitlines() if "=" in line
                 and not line.startswith("file="))
    assert lines["first"] == "0" and lines["second"] == "0", context
    assert lines["active"] == "active" and lines["enabled"] == "enabled", context
    assert lines["same_pid"] == "yes", "a second install.sh run restarted the agent"
    assert lines["status"] == "inspecting 12/30"
    assert set(lines["user"].split()) == {"pvswarm", "dialout", "video"}
    assert "file=/etc/pvswarm/fleet.key pvswarm:pvswarm 600" in report
    assert "file=/etc/pvswarm/agent.toml root:pvswarm 640" in report
    assert "file=/var/lib/pvswarm pvswarm:pvswarm 750" in report
    assert lines["after_stop"] == "inactive"
    assert lines["stopped_cleanly"] == "yes", "the agent did not see SIGTERM and exit cleanly"
    assert "is running and nothing changed" in logs
    assert lines["uninstall"] == "0" and lines["purge"] == "0", context
    assert (lines["unit_after_uninstall"], lines["opt_after_uninstall"]) == ("no", "no")
    assert (lines["config_after_uninstall"], lines["user_after_uninstall"]) == ("yes", "yes")
    assert (lines["config_after_purge"], lines["user_after_purge"]) == ("no", "no")
