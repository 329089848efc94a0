"""A rogue Zenoh process without the fleet secret: captures every SwarmLink frame it can see
and, on command, puts them all back on their original keys (a replay attack), or declares a
copy of every liveliness token of the fleet it has seen (a forged membership).

Commands on stdin: {"cmd": "count", "id": K}, {"cmd": "replay", "id": K} and
{"cmd": "copy_tokens", "id": K}; each answered by {"ev": "reply", "id": K, "data": {key: frames
captured on it}} (for copy_tokens: {token key: 1} for every token copied so far).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Any

import zenoh


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--fleet", default="testfleet")
    parser.add_argument("--listen", required=True)
    parser.add_argument("--connect", action="append", default=[])
    args = parser.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([args.listen]))
    conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    captured: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def capture(sample: zenoh.Sample) -> None:
        with lock:
            captured.append((str(sample.key_expr), sample.payload.to_bytes()))

    session = zenoh.open(conf)
    subscriber = session.declare_subscriber(f"pvswarm/{args.fleet}/msg/*", capture)
    tokens: dict[str, Any] = {}

    def copy(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        with lock:
            if sample.kind == zenoh.SampleKind.PUT and key not in tokens:
                tokens[key] = session.liveliness().declare_token(key)

    sys.stdout.write(json.dumps({"ev": "ready"}) + "\n")
    sys.stdout.flush()
    for line in sys.stdin:
        cmd = json.loads(line)
        with lock:
            frames = list(captured)
        if cmd["cmd"] == "replay":
            for key, frame in frames:
                session.put(key, frame, congestion_control=zenoh.CongestionControl.BLOCK)
        counts: dict[str, int] = {}
        for key, _ in frames:
            counts[key] = counts.get(key, 0) + 1
        if cmd["cmd"] == "copy_tokens":
            if not tokens:
                copier = session.liveliness().declare_subscriber(
                    f"pvswarm/{args.fleet}/alive/**", copy, history=True)
                time.sleep(0.5)
                copier.undeclare()
            with lock:
                counts = dict.fromkeys(tokens, 1)
        sys.stdout.write(json.dumps({"ev": "reply", "id": cmd["id"], "data": counts}) + "\n")
        sys.stdout.flush()
    subscriber.undeclare()
    session.close()


if __name__ == "__main__":
    main()
