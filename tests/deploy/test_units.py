"""The systemd units as systemd itself reads them: verify, security exposure, consistency."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from tests.deploy.conftest import run_install_sh
from tests.support import REPO_ROOT

DEPLOY = REPO_ROOT / "deploy"
SYSTEMD_ANALYZE = shutil.which("systemd-analyze")
needs_systemd_analyze = pytest.mark.skipif(
    SYSTEMD_ANALYZE is None, reason="systemd-analyze is not installed (apt-get install systemd)"
)


def unit_settings(path: Path) -> list[tuple[str, str, str]]:
    """(section, key, value) in file order; comments and blank lines dropped."""
    section = ""
    out = []
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        key, _, value = line.partition("=")
        out.append((section, key, value))
    return out


@pytest.fixture(scope="module")
def installed_root(
    tmp_path_factory: pytest.TempPathFactory, dependency_path: Path, pvswarm_wheel: Path
) -> Path:
    """A staged install plus this host's own units, so dependencies like sysinit.target resolve."""
    root = tmp_path_factory.mktemp("units") / "root"
    root.mkdir()
    run_install_sh("--root", root, "--wheel", pvswarm_wheel, dependency_path=dependency_path,
                   scratch=root.parent)
    host_units = Path("/usr/lib/systemd/system")
    if host_units.is_dir():
        shutil.copytree(host_units, root / "usr/lib/systemd/system", symlinks=True)
    return root


@needs_systemd_analyze
def test_systemd_analyze_verify_is_clean(installed_root: Path) -> None:
    assert SYSTEMD_ANALYZE is not None
    proc = subprocess.run(
        [SYSTEMD_ANALYZE, "verify", f"--root={installed_root}", "--man=no",
         "pvswarm-agent.service", "pvswarm-agent@d2.service"],
        check=False, capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "" and proc.stdout == ""


@needs_systemd_analyze
def test_verify_catches_a_broken_unit(installed_root: Path) -> None:
    assert SYSTEMD_ANALYZE is not None
    units = installed_root / "usr/local/lib/systemd/system"
    broken = units / "pvswarm-broken.service"
    broken.write_text((units / "pvswarm-agent.service").read_text().replace(
        "Type=notify", "Type=notfy"))
    proc = subprocess.run(
        [SYSTEMD_ANALYZE, "verify", f"--root={installed_root}", "--man=no",
         "pvswarm-broken.service"],
        check=False, capture_output=True, text=True,
    )
    assert "notfy" in proc.stderr


@needs_systemd_analyze
@pytest.mark.parametrize("unit", ["pvswarm-agent.service", "pvswarm-agent@.service"])
def test_security_exposure_stays_low(installed_root: Path, unit: str) -> None:
    assert SYSTEMD_ANALYZE is not None
    path = f"/usr/local/lib/systemd/system/{unit}"
    proc = subprocess.run(
        [SYSTEMD_ANALYZE, "security", "--offline=yes", f"--root={installed_root}",
         "--threshold=20", "--no-pager", path],
        check=False, capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    exposure = float(last.split(":")[1].split()[0])
    assert exposure <= 2.0, proc.stdout


def test_template_unit_differs_only_in_instance_settings() -> None:
    single = unit_settings(DEPLOY / "pvswarm-agent.service")
    template = unit_settings(DEPLOY / "pvswarm-agent@.service")
    expected = [
        (section, key, value
         .replace("--config /etc/pvswarm/agent.toml", "--config /etc/pvswarm/%i.toml")
         .replace("pvswarm drone agent (", "pvswarm drone agent %i ("))
        if key != "StateDirectory" else (section, key, "pvswarm/%i")
        for section, key, value in single
    ]
    assert template == expected


def test_unit_is_a_watchdog_supervised_notify_service_without_privileges() -> None:
    settings = {(s, k): v for s, k, v in unit_settings(DEPLOY / "pvswarm-agent.service")}
    service = {k: v for (s, k), v in settings.items() if s == "Service"}
    assert service["Type"] == "notify"
    assert service["NotifyAccess"] == "main"
    assert service["WatchdogSec"]
    assert service["Restart"] == "on-failure"
    assert service["User"] == "pvswarm"
    assert "dialout" in service["SupplementaryGroups"].split()
    assert service["CapabilityBoundingSet"] == ""
    assert service["NoNewPrivileges"] == "yes"
    assert service["ProtectSystem"] == "strict"
    assert service["MemoryDenyWriteExecute"] == "yes"
    assert "ReadWritePaths" not in service, "StateDirectory= is the only writable place"
    families = set(service["RestrictAddressFamilies"].split())
    assert families == {"AF_UNIX", "AF_INET", "AF_INET6", "AF_NETLINK"}
