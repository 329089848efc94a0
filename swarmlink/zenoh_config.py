"""Turn a SwarmLinkConfig into a zenoh.Config: an optional json5 file, then our keys on top;
and size Zenoh's receive runtime before the process opens its first session."""

from __future__ import annotations

import json
import os
from collections.abc import MutableMapping
from typing import Any

import zenoh

from swarmlink.config import SwarmLinkConfig

RUNTIME_ENV = "ZENOH_RUNTIME"
RX_WORKERS = 16


def prepare_runtime(environ: MutableMapping[str, str] = os.environ) -> None:
    """Give Zenoh's receive runtime enough workers that a lost peer cannot stall the others.

    Zenoh closes a dead TCP link with a blocking close() under SO_LINGER, fixed at
    10 s in its build, on one of its receive workers (2 by default). When a
    partition cuts more links at once than there are workers, the surplus links'
    leases, and every live peer's messages, wait up to 10 s for a worker. With
    RX_WORKERS workers a fleet of up to that many drones can lose all its other
    members at once and still see every loss at the lease. Zenoh reads the variable
    once, when the process opens its first session; an operator's own
    ZENOH_RUNTIME is left as it is.
    """
    environ.setdefault(RUNTIME_ENV, f"(rx: (worker_threads: {RX_WORKERS}))")


def build_zenoh_config(config: SwarmLinkConfig) -> Any:
    """A Zenoh peer configuration; raises ValueError for an unreadable file or bad endpoint.

    Keys always set: `mode` (peer), `scouting/multicast/enabled`, the link
    lease, and the largest message Zenoh will reassemble (1 GiB by default; a
    few times `max_payload` here, so nobody can make a node buffer a huge one).
    Endpoints and the multicast interface are set only when given, so a json5
    file can supply e.g. TLS endpoints and certificates (docs/zenoh-tls.json5).
    With no `listen` anywhere Zenoh's default applies: every interface, any port. `scouting/delay`
    (how long `open` waits for scouting; 500 ms by default) becomes 0 unless the
    file sets it: membership is event-driven, so nothing needs to wait.
    """
    if config.zenoh_config is not None:
        try:
            zconf = zenoh.Config.from_file(str(config.zenoh_config))
        except (zenoh.ZError, OSError) as exc:
            raise ValueError(f"zenoh config file {config.zenoh_config}: {exc}") from None
    else:
        zconf = zenoh.Config()
    settings: list[tuple[str, Any]] = [
        ("mode", "peer"),
        ("scouting/multicast/enabled", config.multicast_scouting),
        ("transport/link/tx/lease", config.lease_ms),
        ("transport/link/rx/max_message_size", max(2**20, 2 * config.max_payload + 8192)),
    ]
    if json.loads(str(zconf)).get("scouting", {}).get("delay") is None:
        settings.append(("scouting/delay", 0))
    if config.multicast_interface:
        settings.append(("scouting/multicast/interface", config.multicast_interface))
    if config.listen:
        settings.append(("listen/endpoints", list(config.listen)))
    if config.connect:
        settings.append(("connect/endpoints", list(config.connect)))
    for key, value in settings:
        try:
            zconf.insert_json5(key, json.dumps(value))
        except zenoh.ZError as exc:
            raise ValueError(f"zenoh config {key}={value!r}: {exc}") from None
    return zconf
