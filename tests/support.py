"""Test support: free loopback ports and child processes that are always reaped."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from fleetsim.ports import free_loopback_port, free_loopback_ports

REPO_ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    """A loopback port free for both TCP and UDP (outside the ephemeral range)."""
    return free_loopback_port()


def free_port_block(count: int) -> int:
    """First of `count` consecutive loopback ports that are free (TCP and UDP)."""
    return free_loopback_ports(count)[0]


async def eventually(condition: Callable[[], bool], timeout_s: float = 15.0) -> bool:
    """Poll `condition` on the running loop until it holds or `timeout_s` passes."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while loop.time() < deadline:
        if condition():
            return True
        await asyncio.sleep(0.05)
    return condition()


class ProcessGroup:
    """Starts child processes in their own sessions and kills every one of them on exit."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[bytes]] = []

    def start(
        self,
        args: Sequence[str],
        *,
        env: dict[str, str] | None = None,
        cwd: Path | None = None,
        stdout: int | None = subprocess.PIPE,
        stderr: int | None = subprocess.PIPE,
        stdin: int | None = None,
    ) -> subprocess.Popen[bytes]:
        full_env = {**os.environ, **(env or {})}
        proc = subprocess.Popen(
            list(args), env=full_env, cwd=cwd, stdout=stdout, stderr=stderr, stdin=stdin,
            start_new_session=True,
        )
        self.procs.append(proc)
        return proc

    def python(self, *args: str, **kwargs: object) -> subprocess.Popen[bytes]:
        """Start `python args...` with this interpreter."""
        return self.start([sys.executable, *args], **kwargs)  # type: ignore[arg-type]

    def pvswarm(self, *args: str, **kwargs: object) -> subprocess.Popen[bytes]:
        """Start the `pvswarm` command of this environment."""
        return self.python("-m", "pvswarm", *args, **kwargs)

    @staticmethod
    def kill(proc: subprocess.Popen[bytes], sig: int = signal.SIGKILL) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)

    def close(self, grace_s: float = 3.0) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                self.kill(proc, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for proc in self.procs:
            remaining = max(0.0, deadline - time.monotonic())
            try:
                proc.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                self.kill(proc, signal.SIGKILL)
                proc.wait(timeout=5)
            # The child's session may still hold grandchildren: reap the whole group.
            self.kill(proc, signal.SIGKILL)
            for stream in (proc.stdin, proc.stdout, proc.stderr):
                if stream is not None:
                    stream.close()


@contextlib.contextmanager
def process_group() -> Iterator[ProcessGroup]:
    group = ProcessGroup()
    try:
        yield group
    finally:
        group.close()


def run_sim(procs: ProcessGroup, out: Path, *args: str, timeout: float = 240) -> dict[str, Any]:
    """`pvswarm sim --json --out OUT ARGS...` to its end: its summary; it must exit 0."""
    proc = procs.pvswarm("--log-format", "json", "sim", "--json", "--out", str(out), *args)
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        procs.kill(proc)
        raise
    assert proc.returncode == 0, stderr.decode()[-3000:]
    summary: dict[str, Any] = json.loads(stdout)
    return summary
