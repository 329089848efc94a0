"""Fixtures for the deployment tests: a pvswarm wheel built offline and install.sh runs.

install.sh installs the real wheel into a real virtualenv with pip, offline. Its
dependencies (MAVSDK, Zenoh, OpenCV, ...) are not downloaded: the test environment offers
the ones of this checkout's .venv on PYTHONPATH (without pip, setuptools or pvswarm itself),
so pip finds them satisfied and the release's `pvswarm --help` smoke check can run.
"""

from __future__ import annotations

import base64
import hashlib
import os
import shutil
import subprocess
import sysconfig
import tomllib
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.support import REPO_ROOT

INSTALL_SH = REPO_ROOT / "deploy" / "install.sh"
SYSTEM_PYTHON = Path("/usr/bin/python3")
PACKAGES = tuple(
    pattern.removesuffix("*")
    for pattern in tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    ["tool"]["setuptools"]["packages"]["find"]["include"]
)
NOT_DEPENDENCIES = ("pip", "setuptools", "pkg_resources", "_distutils_hack", "wheel", "pvswarm")

InstallRunner = Callable[..., subprocess.CompletedProcess[str]]


def build_wheel(out_dir: Path) -> Path:
    """A pvswarm wheel of this checkout, built offline by the system interpreter."""
    src = out_dir / "src"
    src.mkdir(parents=True)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO_ROOT / name, src / name)
    for package in PACKAGES:
        shutil.copytree(
            REPO_ROOT / package, src / package,
            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"),
        )
    subprocess.run(
        [str(SYSTEM_PYTHON), "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-index",
         "--no-build-isolation", "--wheel-dir", str(out_dir / "dist"), str(src)],
        check=True, capture_output=True, text=True,
    )
    (wheel,) = (out_dir / "dist").glob("pvswarm-*.whl")
    return wheel


def rebuilt_wheel(wheel: Path, out_dir: Path, tweak: str) -> Path:
    """The same version's wheel with `# tweak` added to deploy/__init__.py: what a build of a
    slightly changed checkout gives (other bytes, same name), its RECORD entry rewritten to
    match. Cheaper than building it: no copy of the tree, no build backend."""
    changed = "deploy/__init__.py"
    out_dir.mkdir(parents=True)
    out = out_dir / wheel.name
    with zipfile.ZipFile(wheel) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        record_name = next(n for n in src.namelist() if n.endswith(".dist-info/RECORD"))
        content = src.read(changed) + f"# {tweak}\n".encode()
        digest = base64.urlsafe_b64encode(hashlib.sha256(content).digest()).rstrip(b"=")
        entry = f"{changed},sha256={digest.decode()},{len(content)}"
        record = [entry if line.startswith(f"{changed},") else line
                  for line in src.read(record_name).decode().splitlines()]
        assert entry in record, f"{changed} is not in {record_name}"
        for info in src.infolist():
            if info.filename == changed:
                dst.writestr(info, content)
            elif info.filename == record_name:
                dst.writestr(info, "\n".join(record) + "\n")
            else:
                dst.writestr(info, src.read(info))
    return out


@pytest.fixture(scope="session")
def wheel_builder(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Path]:
    probe = subprocess.run(
        [str(SYSTEM_PYTHON), "-c", "import setuptools, wheel, pip, venv, ensurepip"],
        check=False, capture_output=True,
    )
    if probe.returncode != 0:
        pytest.skip(
            f"{SYSTEM_PYTHON} cannot build wheels or venvs offline "
            "(apt-get install python3-pip python3-setuptools python3-wheel python3-venv)"
        )

    built: dict[str, Path] = {}

    def build(tweak: str = "") -> Path:
        if tweak not in built:
            out = tmp_path_factory.mktemp("wheel")
            built[tweak] = (rebuilt_wheel(build(), out / "dist", tweak) if tweak
                            else build_wheel(out))
        return built[tweak]

    return build


@pytest.fixture(scope="session")
def pvswarm_wheel(wheel_builder: Callable[[str], Path]) -> Path:
    return wheel_builder("")


@pytest.fixture(scope="session")
def dependency_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """This environment's installed dependencies, minus pip and pvswarm, as one sys.path dir."""
    site = Path(sysconfig.get_paths()["purelib"])
    farm = tmp_path_factory.mktemp("deps")
    for entry in site.iterdir():
        name = entry.name
        if (
            name.startswith(NOT_DEPENDENCIES) or name.startswith("__editable__")
            or name.endswith(".pth") or name == "__pycache__" or name in PACKAGES
        ):
            continue
        (farm / name).symlink_to(entry)
    return farm


def run_install_sh(
    *args: str | Path, dependency_path: Path, scratch: Path, check: bool = True
) -> subprocess.CompletedProcess[str]:
    """Runs deploy/install.sh with the given arguments; never touches the network."""
    env = {
        "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
        "HOME": str(scratch),
        "TMPDIR": str(scratch),
        "PYTHONPATH": str(dependency_path),
        "PIP_NO_INDEX": "1",
        "PIP_NO_CACHE_DIR": "1",
        "PIP_DISABLE_PIP_VERSION_CHECK": "1",
    }
    proc = subprocess.run(
        ["bash", str(INSTALL_SH), *map(str, args)],
        check=False, env=env, capture_output=True, text=True, timeout=600,
    )
    if check and proc.returncode != 0:
        raise AssertionError(
            f"install.sh {' '.join(map(str, args))} exited {proc.returncode}\n"
            f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
        )
    return proc


@pytest.fixture
def run_install(dependency_path: Path, tmp_path: Path) -> InstallRunner:
    def run(*args: str | Path, check: bool = True) -> subprocess.CompletedProcess[str]:
        return run_install_sh(*args, dependency_path=dependency_path, scratch=tmp_path,
                              check=check)

    return run


def requires_root() -> pytest.MarkDecorator:
    return pytest.mark.skipif(os.geteuid() != 0, reason="needs root to set file owners")
