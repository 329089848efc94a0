"""A network lab of Linux network namespaces: each drone host in a namespace of its own, wired by
a veth pair to a bridge in a "switch" namespace; the bridges of two segments are joined by a
trunk veth pair. Cutting the trunk splits the segments; cutting a host's port isolates it.

Nothing touches the host's own network: every link is created inside the lab's namespaces
(`ip -n NS link add ... peer ... netns OTHER`) and every address lives there. Names carry the
creating process id and a random tag, so parallel runs never collide, and namespaces left
by a run that died are removed by the next one. Needs root and iproute2.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import re
import secrets
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from tests.support import REPO_ROOT, ProcessGroup

SUBNET = "10.88.0"
ZENOH_PORT = 7447
_NAME = re.compile(r"^pvlab(\d+)x[0-9a-f]{4}-")


class LabUnavailable(Exception):
    """This machine cannot build the lab (not root, no iproute2, namespaces not permitted)."""


def ip(*args: str) -> str:
    """Run `ip args...`; raise RuntimeError with its stderr when it fails."""
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")
    return done.stdout


def check_lab_possible() -> None:
    if shutil.which("ip") is None:
        raise LabUnavailable("iproute2's `ip` command is not installed")
    if os.geteuid() != 0:
        raise LabUnavailable("network namespaces need root")
    probe = f"pvlab{os.getpid()}x{secrets.token_hex(2)}-probe"
    try:
        ip("netns", "add", probe)
    except RuntimeError as exc:
        if "not permitted" in str(exc).lower():
            raise LabUnavailable(f"root, but may not create namespaces: {exc}") from None
        raise
    ip("netns", "del", probe)


def remove_stale_namespaces() -> None:
    """Delete lab namespaces whose creating process is gone."""
    for line in ip("netns", "list").splitlines():
        name = line.split()[0] if line.strip() else ""
        match = _NAME.match(name)
        if match and not Path(f"/proc/{match[1]}").exists():
            with contextlib.suppress(RuntimeError):
                ip("netns", "del", name)


class Host:
    """One drone host process (tests/partition/hosts.py) in its namespace."""

    def __init__(self, drone_id: str, namespace: str, proc: subprocess.Popen[bytes]) -> None:
        self.drone_id = drone_id
        self.namespace = namespace
        self.proc = proc
        self.status: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with contextlib.suppress(ValueError):
                status = json.loads(line)
                with self._lock:
                    self.status = status

    def latest(self) -> dict[str, Any]:
        with self._lock:
            return dict(self.status)

    def send(self, **command: Any) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write((json.dumps(command) + "\n").encode())
        self.proc.stdin.flush()


class NetnsLab:
    """`with NetnsLab(segments, workdir) as lab:` builds the lab; leaving tears it all down."""

    def __init__(self, segments: dict[str, list[str]], workdir: Path, *,
                 gossip: bool = False) -> None:
        self.gossip = gossip
        self.prefix = f"pvlab{os.getpid()}x{secrets.token_hex(2)}"
        self.segments = segments
        self.workdir = workdir
        self.switch = f"{self.prefix}-sw"
        self.namespaces: list[str] = []
        self.hosts: dict[str, Host] = {}
        self.procs = ProcessGroup()
        self.secret = secrets.token_hex(32)
        self._logs: list[IO[bytes]] = []
        self.number = {d: i + 1 for i, d in enumerate(d for g in segments.values() for d in g)}

    def host_ns(self, drone_id: str) -> str:
        return f"{self.prefix}-h{drone_id}"

    def address(self, drone_id: str) -> str:
        return f"{SUBNET}.{self.number[drone_id]}"

    def _add_namespace(self, name: str) -> None:
        ip("netns", "add", name)
        self.namespaces.append(name)
        ip("-n", name, "link", "set", "lo", "up")

    def build(self) -> None:
        remove_stale_namespaces()
        self._add_namespace(self.switch)
        names = list(self.segments)
        for seg in names:
            ip("-n", self.switch, "link", "add", f"br{seg}", "type", "bridge")
            ip("-n", self.switch, "link", "set", f"br{seg}", "up")
        for left, right in itertools.pairwise(names):
            ip("-n", self.switch, "link", "add", f"t{left}{right}", "type", "veth",
               "peer", "name", f"t{right}{left}")
            for a, b in ((left, right), (right, left)):
                ip("-n", self.switch, "link", "set", f"t{a}{b}", "master", f"br{a}", "up")
        for seg, drones in self.segments.items():
            for drone in drones:
                ns = self.host_ns(drone)
                self._add_namespace(ns)
                port = f"p{self.number[drone]}"
                ip("-n", self.switch, "link", "add", port, "type", "veth",
                   "peer", "name", "eth0", "netns", ns)
                ip("-n", self.switch, "link", "set", port, "master", f"br{seg}", "up")
                ip("-n", ns, "addr", "add", f"{self.address(drone)}/24", "dev", "eth0")
                ip("-n", ns, "link", "set", "eth0", "up")

    def teardown(self) -> None:
        self.procs.close()
        for handle in self._logs:
            handle.close()
        for name in reversed(self.namespaces):
            with contextlib.suppress(RuntimeError):
                ip("netns", "del", name)
        self.namespaces.clear()

    def __enter__(self) -> NetnsLab:
        try:
            self.build()
        except BaseException:
            self.teardown()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.teardown()

    # -- hosts ------------------------------------------------------------------------------

    @property
    def zenoh_config(self) -> Path:
        """Gossip off by default, as in the simulation's partitioned runs: every host dials
        every host started before it, so the mesh is whole without it."""
        path = self.workdir / "zenoh-lab.json5"
        if not path.exists():
            path.write_text(json.dumps({"scouting": {"multicast": {"enabled": False},
                                                     "gossip": {"enabled": self.gossip}}}))
        return path

    def start_host(self, drone_id: str, *, policy: str, grace_s: float = 60.0,
                   lease_ms: int = 500) -> Host:
        """Start a drone host in its namespace; it dials every host started before it."""
        ns = self.host_ns(drone_id)
        connect = [a for d in self.hosts for a in ("--connect",
                   f"tcp/{self.address(d)}:{ZENOH_PORT}")]
        log = (self.workdir / f"host-{drone_id}.log").open("ab")
        self._logs.append(log)
        proc = self.procs.start(
            ["ip", "netns", "exec", ns, sys.executable, "-m", "tests.partition.hosts",
             "--id", drone_id, "--listen", f"tcp/{self.address(drone_id)}:{ZENOH_PORT}",
             *connect, "--policy", policy, "--grace", str(grace_s),
             "--lease-ms", str(lease_ms), "--data-dir", str(self.workdir / f"h{drone_id}"),
             "--secret", self.secret, "--zenoh-config", str(self.zenoh_config)],
            cwd=REPO_ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log.fileno(),
        )
        host = self.hosts[drone_id] = Host(drone_id, ns, proc)
        return host

    def log_tail(self, lines: int = 15) -> str:
        """The end of every host's log, for a failure message."""
        out = []
        for drone in self.hosts:
            path = self.workdir / f"host-{drone}.log"
            text = path.read_text(errors="replace").splitlines() if path.exists() else []
            out.append(f"--- host {drone}\n" + "\n".join(text[-lines:]))
        return "\n".join(out)

    # -- links ------------------------------------------------------------------------------

    def set_trunk(self, left: str, right: str, *, up: bool) -> None:
        ip("-n", self.switch, "link", "set", f"t{left}{right}", "up" if up else "down")

    def set_port(self, drone_id: str, *, up: bool) -> None:
        ip("-n", self.switch, "link", "set", f"p{self.number[drone_id]}", "up" if up else "down")

    # -- waiting ----------------------------------------------------------------------------

    def wait(self, condition: Callable[[dict[str, dict[str, Any]]], bool], timeout_s: float,
             what: str) -> float:
        """Wait until `condition(statuses by drone)` holds; the seconds it took."""
        start = time.monotonic()
        while time.monotonic() - start < timeout_s:
            for drone, host in self.hosts.items():
                if host.proc.poll() is not None:
                    raise AssertionError(f"host {drone} exited with {host.proc.returncode}\n"
                                         + self.log_tail())
            statuses = {d: h.latest() for d, h in self.hosts.items()}
            if all(statuses.values()) and condition(statuses):
                return time.monotonic() - start
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}\n"
                             + json.dumps({d: h.latest() for d, h in self.hosts.items()},
                                          indent=1)[-4000:] + "\n" + self.log_tail())


