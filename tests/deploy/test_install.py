"""deploy/install.sh into staging roots: layout, modes, idempotence, update, rollback, removal."""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from agent.config import load_config, read_secret_file
from tests.deploy.conftest import INSTALL_SH, InstallRunner, requires_root, run_install_sh
from tests.support import REPO_ROOT

UNIT_DIR = "usr/local/lib/systemd/system"
WANTS = "etc/systemd/system/multi-user.target.wants"


def snapshot(root: Path) -> dict[str, tuple[object, ...]]:
    """Every path under root with its type, mode, owner, size, mtime and content digest."""
    out: dict[str, tuple[object, ...]] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in [*dirnames, *filenames]:
            path = Path(dirpath) / name
            info = path.lstat()
            if stat.S_ISLNK(info.st_mode):
                out[str(path.relative_to(root))] = ("link", os.readlink(path))
            elif stat.S_ISREG(info.st_mode):
                digest = hashlib.sha256(path.read_bytes()).hexdigest()
                out[str(path.relative_to(root))] = (
                    info.st_mode, info.st_uid, info.st_gid, info.st_mtime_ns, digest,
                )
            else:
                out[str(path.relative_to(root))] = (info.st_mode, info.st_uid, info.st_gid)
    return out


def mode(path: Path) -> int:
    return stat.S_IMODE(path.lstat().st_mode)


def minimal_etc(root: Path) -> None:
    """The account files of a freshly built image: root, dialout and video exist."""
    etc = root / "etc"
    etc.mkdir(parents=True)
    (etc / "passwd").write_text("root:x:0:0:root:/root:/bin/bash\n")
    (etc / "group").write_text("root:x:0:\ndialout:x:20:\nvideo:x:44:\n")
    (etc / "shadow").write_text("root:*:19000:0:99999:7:::\n")
    (etc / "gshadow").write_text("root:*::\ndialout:*::\nvideo:*::\n")
    for name in ("shadow", "gshadow"):
        (etc / name).chmod(0o640)


def account(root: Path, db: str, name: str) -> list[str] | None:
    for line in (root / "etc" / db).read_text().splitlines():
        fields = line.split(":")
        if fields[0] == name:
            return fields
    return None


@pytest.fixture(scope="module")
def staged_once(tmp_path_factory: pytest.TempPathFactory, dependency_path: Path,
                pvswarm_wheel: Path) -> Path:
    """One install into a staging root; each test gets its own copy (`staged`)."""
    scratch = tmp_path_factory.mktemp("staged")
    root = scratch / "root"
    root.mkdir()
    run_install_sh("--root", root, "--wheel", pvswarm_wheel, "--drone-id", "d1",
                   "--fleet-id", "plant-a", dependency_path=dependency_path, scratch=scratch)
    return root


@pytest.fixture
def staged(tmp_path: Path, staged_once: Path) -> Path:
    """A fresh staging root holding that install: owners, modes, times and links kept."""
    return copied_tree(staged_once, tmp_path / "root")


@pytest.fixture(scope="module")
def image_once(tmp_path_factory: pytest.TempPathFactory, dependency_path: Path,
               pvswarm_wheel: Path) -> Path:
    """One install into the root of a freshly built image (its account files present); each
    test gets its own copy (`image`)."""
    scratch = tmp_path_factory.mktemp("image")
    root = scratch / "image"
    minimal_etc(root)
    run_install_sh("--root", root, "--wheel", pvswarm_wheel, dependency_path=dependency_path,
                   scratch=scratch)
    return root


@pytest.fixture
def image(tmp_path: Path, image_once: Path) -> Path:
    """A fresh copy of that installed image: owners, modes, times and links kept."""
    return copied_tree(image_once, tmp_path / "image")


def copied_tree(source: Path, target: Path) -> Path:
    """`source` copied to `target` as `cp -a` copies it (owners, modes, times, links)."""
    subprocess.run(["cp", "-a", str(source), str(target)], check=True)
    return target


def test_root_install_lays_out_every_file_with_its_mode(staged: Path) -> None:
    current = staged / "opt/pvswarm/current"
    target = os.readlink(current)
    assert target.startswith("releases/pvswarm-0.1.0-")
    release = staged / "opt/pvswarm" / target
    assert (release / ".complete").exists()
    entry = release / "bin/pvswarm"
    assert mode(entry) & 0o111
    # pip writes `#!PYTHON`, or a /bin/sh `exec PYTHON` preamble when the path is long.
    preamble = "\n".join(entry.read_text().splitlines()[:3])
    assert f"/opt/pvswarm/{target}/bin/python" in preamble
    for script in (release / "bin").iterdir():
        if script.is_file() and not script.is_symlink():
            assert str(staged) not in script.read_text(errors="replace"), script
    assert mode(staged / "opt/pvswarm/install.sh") == 0o755

    for unit in ("pvswarm-agent.service", "pvswarm-agent@.service"):
        installed = staged / UNIT_DIR / unit
        assert installed.read_bytes() == (REPO_ROOT / "deploy" / unit).read_bytes()
        assert mode(installed) == 0o644
    assert mode(staged / "usr/local/lib/sysusers.d/pvswarm.conf") == 0o644
    assert mode(staged / "usr/local/lib/tmpfiles.d/pvswarm.conf") == 0o644
    wants = staged / WANTS / "pvswarm-agent.service"
    assert os.readlink(wants) == "/usr/local/lib/systemd/system/pvswarm-agent.service"

    assert mode(staged / "etc/pvswarm") == 0o755
    config_path = staged / "etc/pvswarm/agent.toml"
    assert mode(config_path) == 0o640
    config = load_config(config_path)
    assert (config.drone_id, config.fleet_id) == ("d1", "plant-a")
    assert config.fleet_secret_file == "/etc/pvswarm/fleet.key"
    assert config.data_dir == "/var/lib/pvswarm"
    assert config.autopilot.url == "serial:///dev/ttyAMA0:921600"
    assert not config.swarmlink_config(b"\0" * 16).multicast_scouting

    secret_path = staged / "etc/pvswarm/fleet.key"
    assert mode(secret_path) == 0o600
    secret = read_secret_file(secret_path, key="fleet_secret_file")
    assert len(secret) == 64
    int(secret, 16)


def test_second_run_changes_nothing(
    staged: Path, run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    before = snapshot(staged)
    proc = run_install("--root", staged, "--wheel", pvswarm_wheel, "--drone-id", "other")
    assert "already installed" in proc.stderr
    assert "keeping existing" in proc.stderr
    assert snapshot(staged) == before


def test_each_fleet_gets_its_own_random_secret(
    staged: Path, tmp_path: Path, run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    other = tmp_path / "other"
    other.mkdir()
    run_install("--root", other, "--wheel", pvswarm_wheel, "--no-enable")
    assert (other / "etc/pvswarm/fleet.key").read_bytes() != (
        staged / "etc/pvswarm/fleet.key"
    ).read_bytes()
    assert not (other / WANTS).exists()


def test_operator_config_is_never_overwritten(
    staged: Path, run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    config = staged / "etc/pvswarm/agent.toml"
    edited = config.read_text().replace('altitude_m = 20.0', 'altitude_m = 35.0')
    config.write_text(edited)
    run_install("--root", staged, "--wheel", pvswarm_wheel, "--config", INSTALL_SH)
    assert config.read_text() == edited


def test_secret_file_is_installed_and_replaces_a_different_one(
    staged: Path, tmp_path: Path, run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    fleet_key = tmp_path / "fleet.key"
    fleet_key.write_text("0123456789abcdef0123456789abcdef\n")
    proc = run_install("--root", staged, "--wheel", pvswarm_wheel, "--secret-file", fleet_key)
    installed = staged / "etc/pvswarm/fleet.key"
    assert installed.read_bytes() == fleet_key.read_bytes()
    assert mode(installed) == 0o600
    assert "replacing the fleet secret" in proc.stderr


def test_too_short_secret_is_refused(
    tmp_path: Path, run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    root = tmp_path / "root"
    root.mkdir()
    short = tmp_path / "short.key"
    short.write_text("tooshort\n")
    proc = run_install("--root", root, "--wheel", pvswarm_wheel, "--secret-file", short,
                       check=False)
    assert proc.returncode != 0
    assert "a secret needs >= 16" in proc.stderr
    assert not (root / "etc/pvswarm/fleet.key").exists()


@requires_root()
def test_image_root_gets_the_user_in_dialout_and_owned_files(image: Path) -> None:
    root = image
    user = account(root, "passwd", "pvswarm")
    assert user is not None
    uid, gid = int(user[2]), int(user[3])
    assert user[5:] == ["/var/lib/pvswarm", "/usr/sbin/nologin"]
    assert 0 < uid < 1000
    for group in ("dialout", "video"):
        members = account(root, "group", group)
        assert members is not None
        assert "pvswarm" in members[3].split(",")
    secret = (root / "etc/pvswarm/fleet.key").stat()
    assert (secret.st_uid, secret.st_gid) == (uid, gid)
    config = (root / "etc/pvswarm/agent.toml").stat()
    assert (config.st_uid, config.st_gid) == (0, gid)


def test_instances_get_their_own_configs_and_units(
    tmp_path: Path, run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    root = tmp_path / "rig"
    root.mkdir()
    run_install("--root", root, "--wheel", pvswarm_wheel, "--instance", "d2",
                "--instance", "d3")
    for name in ("d2", "d3"):
        config = load_config(root / f"etc/pvswarm/{name}.toml")
        assert config.drone_id == name
        assert config.data_dir == f"/var/lib/pvswarm/{name}"
        link = root / WANTS / f"pvswarm-agent@{name}.service"
        assert os.readlink(link) == "/usr/local/lib/systemd/system/pvswarm-agent@.service"
    assert not (root / "etc/pvswarm/agent.toml").exists()
    assert not (root / WANTS / "pvswarm-agent.service").exists()


def test_update_keeps_the_previous_release_and_rollback_switches_back(
    staged: Path, run_install: InstallRunner, wheel_builder: Callable[[str], Path],
    pvswarm_wheel: Path,
) -> None:
    opt = staged / "opt/pvswarm"
    first = os.readlink(opt / "current")
    second_wheel = wheel_builder("second build")
    run_install("--root", staged, "--wheel", second_wheel)
    second = os.readlink(opt / "current")
    assert second != first
    assert os.readlink(opt / "previous") == first

    run_install("--root", staged, "--rollback")
    assert os.readlink(opt / "current") == first
    assert os.readlink(opt / "previous") == second

    third_wheel = wheel_builder("third build")
    run_install("--root", staged, "--wheel", third_wheel)
    third = os.readlink(opt / "current")
    releases = sorted(p.name for p in (opt / "releases").iterdir())
    assert releases == sorted({first.split("/")[1], third.split("/")[1]})
    assert os.readlink(opt / "previous") == first


def test_rollback_without_a_previous_release_fails_cleanly(
    staged: Path, run_install: InstallRunner
) -> None:
    before = snapshot(staged)
    proc = run_install("--root", staged, "--rollback", check=False)
    assert proc.returncode != 0
    assert "no previous release" in proc.stderr
    assert snapshot(staged) == before


def test_uninstall_removes_the_software_and_keeps_config_data_and_secret(
    staged: Path, run_install: InstallRunner
) -> None:
    data = staged / "var/lib/pvswarm/kb.sqlite"
    data.parent.mkdir(parents=True)
    data.write_text("mission state")
    kept = {
        path: content
        for path, content in snapshot(staged).items()
        if path.startswith(("etc/pvswarm", "var/lib/pvswarm"))
    }
    run_install("--root", staged, "--uninstall")
    left = {path: content for path, content in snapshot(staged).items()
            if (staged / path).is_file() or (staged / path).is_symlink()}
    assert left == {path: c for path, c in kept.items() if (staged / path).is_file()}
    assert not (staged / "opt/pvswarm").exists()
    assert not list((staged / UNIT_DIR).iterdir())

    run_install("--root", staged, "--uninstall", "--purge")
    assert not (staged / "etc/pvswarm").exists()
    assert not (staged / "var/lib/pvswarm").exists()


@requires_root()
def test_purge_removes_the_user_from_an_image(image: Path, run_install: InstallRunner) -> None:
    root = image
    run_install("--root", root, "--uninstall")
    assert account(root, "passwd", "pvswarm") is not None
    run_install("--root", root, "--uninstall", "--purge")
    assert account(root, "passwd", "pvswarm") is None
    assert account(root, "group", "pvswarm") is None
    dialout = account(root, "group", "dialout")
    assert dialout is not None
    assert "pvswarm" not in dialout[3].split(",")


def test_dry_run_prints_every_action_and_changes_nothing(
    tmp_path: Path, run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    root = tmp_path / "root"
    root.mkdir()
    proc = run_install("--root", root, "--wheel", pvswarm_wheel, "--dry-run")
    assert list(root.iterdir()) == []
    out = proc.stdout
    for action in ("-m venv", "pip install", "pvswarm-agent.service", "sysusers.d/pvswarm.conf",
                   "write " + str(root / "etc/pvswarm/agent.toml"),
                   "generate a random fleet secret", "ln -sfn", "enable"):
        assert action in out, action


def test_dry_run_of_update_uninstall_and_purge_changes_nothing(
    staged: Path, run_install: InstallRunner, wheel_builder: Callable[[str], Path]
) -> None:
    before = snapshot(staged)
    run_install("--root", staged, "--wheel", wheel_builder("second build"), "--dry-run")
    run_install("--root", staged, "--uninstall", "--purge", "--dry-run")
    assert snapshot(staged) == before


@pytest.mark.parametrize(
    "args",
    [["--keep", "0"], ["--purge"], ["--bogus"], ["--drone-id", "bad id!"],
     ["--root", "/nonexistent/dir"]],
)
def test_bad_arguments_are_usage_errors(
    tmp_path: Path, run_install: InstallRunner, args: list[str]
) -> None:
    proc = run_install(*args, "--dry-run", check=False)
    assert proc.returncode == 64, proc.stderr
    assert "see --help" in proc.stderr


def test_interpreter_under_a_home_directory_is_refused(
    tmp_path: Path, run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    home_python = tmp_path / "home-python"
    if not str(tmp_path).startswith(("/home/", "/root/")):
        fake_home = Path("/root") if os.geteuid() == 0 else Path.home()
        candidates = sorted(fake_home.glob(".pyenv/versions/3.1[1-9]*/bin/python3"))
        if not candidates:
            pytest.skip("no interpreter under a home directory on this machine")
        home_python = candidates[0]
    root = tmp_path / "root"
    root.mkdir()
    proc = run_install("--root", root, "--wheel", pvswarm_wheel, "--python", home_python,
                       check=False)
    assert proc.returncode != 0
    assert "ProtectHome" in proc.stderr
    assert list(root.iterdir()) == []


def test_install_script_is_shellcheck_clean() -> None:
    shellcheck = shutil.which("shellcheck")
    if shellcheck is None:
        pytest.skip("shellcheck is not installed (apt-get install shellcheck)")
    proc = subprocess.run(
        [shellcheck, str(INSTALL_SH)], check=False, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stdout


@requires_root()
def test_first_boot_of_a_staged_image_creates_the_user_and_fixes_owners(
    staged: Path,
) -> None:
    """What systemd-sysusers and systemd-tmpfiles do at the first boot of the image."""
    tools = [shutil.which("systemd-sysusers"), shutil.which("systemd-tmpfiles")]
    if None in tools:
        pytest.skip("systemd-sysusers/systemd-tmpfiles are not installed (apt-get install systemd)")
    secret = staged / "etc/pvswarm/fleet.key"
    assert secret.stat().st_uid == 0  # no user yet when it was staged
    minimal = staged.parent / "minimal"
    minimal_etc(minimal)
    for name in ("passwd", "group", "shadow", "gshadow"):
        shutil.copy2(minimal / "etc" / name, staged / "etc" / name)
    subprocess.run([tools[0], f"--root={staged}",
                    str(staged / "usr/local/lib/sysusers.d/pvswarm.conf")],
                   check=True, capture_output=True)
    subprocess.run([tools[1], f"--root={staged}", "--create",
                    str(staged / "usr/local/lib/tmpfiles.d/pvswarm.conf")],
                   check=True, capture_output=True)
    user = account(staged, "passwd", "pvswarm")
    assert user is not None
    uid, gid = int(user[2]), int(user[3])
    assert (secret.stat().st_uid, secret.stat().st_gid, mode(secret)) == (uid, gid, 0o600)
    config = (staged / "etc/pvswarm/agent.toml").stat()
    assert (config.st_uid, config.st_gid) == (0, gid)
    state = staged / "var/lib/pvswarm"
    assert (state.stat().st_uid, mode(state)) == (uid, 0o750)


def test_dry_run_on_a_live_host_plans_user_units_and_start(
    run_install: InstallRunner, pvswarm_wheel: Path
) -> None:
    existed = Path("/opt/pvswarm").exists()
    proc = run_install("--wheel", pvswarm_wheel, "--dry-run")
    for action in ("systemd-sysusers /usr/local/lib/sysusers.d/pvswarm.conf",
                   "systemd-tmpfiles --create /usr/local/lib/tmpfiles.d/pvswarm.conf",
                   "systemctl daemon-reload", "systemctl --quiet enable pvswarm-agent.service"):
        assert action in proc.stdout, action
    assert "systemctl start pvswarm-agent.service" in proc.stdout or (
        "systemctl restart pvswarm-agent.service" in proc.stdout
    )
    assert Path("/opt/pvswarm").exists() == existed
