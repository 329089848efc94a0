"""Free loopback ports for local fleets and tests, chosen outside the kernel's ephemeral range.

Ports the kernel hands out for outgoing connections (32768-60999 on Linux by default) can
be taken by any process between our check and our bind; ports below that range are only
ever taken by someone binding them on purpose, so a checked port stays free far more often.
"""

from __future__ import annotations

import random
import socket

LOW, HIGH = 20_000, 32_000
_rng = random.Random()
_given: set[int] = set()


def _is_free(port: int) -> bool:
    for kind in (socket.SOCK_STREAM, socket.SOCK_DGRAM):
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


def free_loopback_port() -> int:
    """A port free on 127.0.0.1 for both TCP and UDP, not handed out before by this process."""
    return free_loopback_ports(1)[0]


def free_loopback_ports(count: int) -> list[int]:
    """`count` consecutive ports (base, base+1, ...), each free for TCP and UDP on loopback."""
    for _ in range(500):
        base = _rng.randrange(LOW, HIGH - count)
        block = range(base, base + count)
        if _given.isdisjoint(block) and all(_is_free(p) for p in block):
            _given.update(block)
            return list(block)
    raise RuntimeError(f"no {count} free consecutive loopback ports in {LOW}-{HIGH}")
