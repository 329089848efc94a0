"""Zenoh mTLS and access control as documented in docs/zenoh-tls.json5, on loopback."""

from __future__ import annotations

import asyncio
import json
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zenoh

from swarmlink import SwarmLinkConfig, SwarmLinkNode
from tests.support import REPO_ROOT, free_port
from tests.swarmlink.msgs import Note

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")
SECRET = b"tls-test-fleet-secret"


def openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


def make_ca(folder: Path, name: str) -> None:
    openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
            "-days", "2", "-subj", f"/CN={name}", "-keyout", f"{name}.key",
            "-out", f"{name}.pem", cwd=folder)


def make_cert(folder: Path, ca: str, cn: str) -> None:
    openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
            "-subj", f"/CN={cn}", "-addext", "subjectAltName=IP:127.0.0.1",
            "-keyout", f"{cn}.key", "-out", f"{cn}.csr", cwd=folder)
    openssl("x509", "-req", "-in", f"{cn}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
            "-CAcreateserial", "-days", "2", "-copy_extensions", "copy", "-out", f"{cn}.pem",
            cwd=folder)


def zenoh_file(folder: Path, cn: str, port: int, connect: list[int], ca: str = "ca") -> Path:
    """The documented example, with this test's files, ports and drone names."""
    tls = {
        "root_ca_certificate": str(folder / "ca.pem"),
        "listen_certificate": str(folder / f"{cn}.pem"),
        "listen_private_key": str(folder / f"{cn}.key"),
        "connect_certificate": str(folder / f"{cn}.pem"),
        "connect_private_key": str(folder / f"{cn}.key"),
        "enable_mtls": True, "verify_name_on_connect": True, "close_link_on_expiration": True,
    }
    doc: dict[str, Any] = json.loads(str(zenoh.Config.from_file(
        str(REPO_ROOT / "docs" / "zenoh-tls.json5"))))["access_control"]
    for rule in doc["rules"]:
        rule["key_exprs"] = ["pvswarm/tlsfleet/**"]
    doc["subjects"] = [{"id": "fleet", "cert_common_names": ["d1", "d2"]}]
    config = {
        "listen": {"endpoints": [f"tls/127.0.0.1:{port}"]},
        "connect": {"endpoints": [f"tls/127.0.0.1:{p}" for p in connect]},
        "transport": {"link": {"tls": tls}},
        "access_control": {k: v for k, v in doc.items() if v is not None},
    }
    path = folder / f"{cn}-{port}.json5"
    path.write_text(json.dumps(config))
    return path


def node(drone_id: str, path: Path) -> SwarmLinkNode:
    return SwarmLinkNode(SwarmLinkConfig(
        drone_id=drone_id, fleet_id="tlsfleet", fleet_secret=SECRET, zenoh_config=path,
    ))


async def until(predicate: Callable[[], bool], timeout_s: float = 15.0) -> None:
    deadline = asyncio.get_running_loop().time() + timeout_s
    while not predicate():
        assert asyncio.get_running_loop().time() < deadline, "condition not met"
        await asyncio.sleep(0.01)


async def test_mtls_peers_talk_and_uncertified_or_unlisted_ones_get_nothing(
    tmp_path: Path,
) -> None:
    make_ca(tmp_path, "ca")
    make_ca(tmp_path, "other-ca")
    for cn in ("d1", "d2", "d8"):
        make_cert(tmp_path, "ca", cn)
    make_cert(tmp_path, "other-ca", "d9")
    ports = [free_port() for _ in range(4)]
    a = node("d1", zenoh_file(tmp_path, "d1", ports[0], []))
    b = node("d2", zenoh_file(tmp_path, "d2", ports[1], [ports[0]]))
    unlisted = node("d8", zenoh_file(tmp_path, "d8", ports[2], [ports[0]]))  # right CA
    foreign = node("d9", zenoh_file(tmp_path, "d9", ports[3], [ports[0]]))  # wrong CA
    got: list[tuple[str, str]] = []
    a.client().register(Note, lambda m, s: got.append((s, m.text)))
    async with a, b, unlisted, foreign:
        await until(lambda: a.peers == {"d2"} and b.peers == {"d1"})
        await asyncio.sleep(0.5)
        for outsider in (unlisted, foreign):
            outsider.client().forward(Note, Note(text=f"from {outsider.self_id}"))
        b.client().forward(Note, Note(text="from d2"))
        await until(lambda: got == [("d2", "from d2")])
        await asyncio.sleep(0.3)
        assert got == [("d2", "from d2")]
        assert a.peers == {"d2"} and unlisted.peers == frozenset() == foreign.peers
        assert a.metrics.dropped() == 0  # refused by Zenoh, never even reached SwarmLink
