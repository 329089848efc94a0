"""Hostile and broken plan files: every one refused in one bounded line naming file, item and
key, with exit status 2 from the commands that read plans and nothing started or sent."""

from __future__ import annotations

import json
import sys
import time
import tracemalloc
from pathlib import Path

import pytest

from auction.messages import MAX_WAYPOINTS
from bounded import MAX_MESSAGE_CHARS
from ground.plan_file import MAX_ID_CHARS, PLAN_LIMITS, PlanError, read_plan
from pvswarm.main import main
from tests.support import ProcessGroup

LONGEST_LINE = 2 * MAX_MESSAGE_CHARS  # the path plus one bounded message


def write(tmp_path: Path, name: str, content: object) -> Path:
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def point(lon: object, lat: object, fid: object = None) -> dict[str, object]:
    feature: dict[str, object] = {"type": "Feature", "properties": {},
                                  "geometry": {"type": "Point", "coordinates": [lon, lat]}}
    if fid is not None:
        feature["id"] = fid
    return feature


def collection(*features: object) -> dict[str, object]:
    return {"type": "FeatureCollection", "features": list(features)}


def line(fid: str, vertices: int = 2) -> dict[str, object]:
    coords = [[8.0 + k * 1e-4, 47.0] for k in range(vertices)]
    return {"type": "Feature", "id": fid, "properties": {},
            "geometry": {"type": "LineString", "coordinates": coords}}


def qgc(*jump_ids: object) -> dict[str, object]:
    items = [{"type": "SimpleItem", "command": 16, "doJumpId": j,
              "params": [0, 0, 0, None, 47.0 + n * 1e-4, 8.0, 20]}
             for n, j in enumerate(jump_ids)]
    return {"fileType": "Plan", "version": 1, "mission": {"items": items}}


def refusal(path: Path) -> str:
    with pytest.raises(PlanError) as caught:
        read_plan(path)
    message = str(caught.value)
    assert message.startswith(str(path)) and "\n" not in message
    assert len(message) <= LONGEST_LINE, message[:400]
    return message


@pytest.mark.parametrize(("name", "content", "expected"), [
    ("deep.geojson", "[" * 5000, "line 1: nested more than 32 levels deep"),
    ("digits.geojson", json.dumps(collection(point(8.0, 47.0))).replace("47.0", "4" * 400),
     "a number of more than 40 characters ('4444"),
    ("int.geojson", json.dumps(collection(point(8.0, 47.0))).replace("47.0", "9" * 5000),
     "a number of more than 40 characters"),
    ("huge.geojson", json.dumps(collection(point(8.0, 47.0))).replace("47.0", "1e999"),
     "'1e999' is too large a number"),
    ("nan.geojson", '{"type": "FeatureCollection", "features": [NaN]}', "NaN is not a number"),
    ("field.csv", "id,lat,lon\nw1," + "4" * 131_073 + ",8\n", "line 2: not valid CSV: field"),
    ("digits.csv", "id,lat,lon\nw1," + "4" * 5000 + ",8\n",
     "line 2, field 2 of 3: 5000 characters, over 4096"),
    ("long.csv", "id,lat,lon\nw1,47," + "8" * 100 + "\n", "line 2: lon '8888"),
    ("latin1.csv", "id,lat,lon\nw\xe9,47,8\n".encode("latin-1"), "line 2: not UTF-8 text"),
    ("id65.csv", f"id,lat,lon\n{'x' * 65},47,8\n", "line 2: id 'xxxx"),
    ("id65.geojson", collection(point(8.0, 47.0, "p" * 65)), "feature 0 ('pppp"),
    ("row64.geojson", collection(line("r" * 64)), "vertex 0: waypoint id <row>-<k> 'rrrr"),
    ("jump64.plan", qgc("7" * 63), "mission item 0: waypoint id wp<doJumpId> 'wp777"),
    ("jumpint.plan", qgc(int("7" * 64)), "a number of more than 40 characters"),
    ("jump-bad.plan", qgc([1]), "mission item 0: doJumpId [1] is not a number or name"),
])
def test_each_reproducer_is_one_clear_bounded_line(
    tmp_path: Path, name: str, content: object, expected: str
) -> None:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        write(tmp_path, name, content)
    message = refusal(path)
    assert expected in message, message
    if name.startswith(("id", "row", "jump64")):
        assert f"1-{MAX_ID_CHARS} characters" in message


def test_ids_are_as_long_as_the_fleet_takes_and_no_longer(tmp_path: Path) -> None:
    longest = "r" * (MAX_ID_CHARS - 2)  # becomes r…r-0 and r…r-1: exactly the limit
    got = read_plan(write(tmp_path, "ok.geojson", collection(line(longest))))
    assert [len(w.id) for w in got] == [MAX_ID_CHARS, MAX_ID_CHARS]
    assert "must be 1-64" in refusal(write(tmp_path, "no.geojson",
                                           collection(line(longest + "r"))))


def test_more_waypoints_than_the_auction_takes_are_refused_at_the_first_one_over(
    tmp_path: Path,
) -> None:
    rows = "".join(f"w{n},47.{n:06d},8.0\n" for n in range(MAX_WAYPOINTS))
    assert len(read_plan(write(tmp_path, "full.csv", rows))) == MAX_WAYPOINTS
    message = refusal(write(tmp_path, "over.csv", rows + "one,47.5,8.0\n"))
    assert f"line {MAX_WAYPOINTS + 1}: more than {MAX_WAYPOINTS} waypoints" in message
    message = refusal(write(tmp_path, "over.geojson",
                            collection(line("row", MAX_WAYPOINTS + 1))))
    assert f"vertex {MAX_WAYPOINTS}: more than {MAX_WAYPOINTS} waypoints" in message


def _points_file(tmp_path: Path, count: int, name: str) -> Path:
    feature = ('{"type":"Feature","properties":{"id":"p%d"},"geometry":'
               '{"type":"Point","coordinates":[-120.0612345,35.3812345]}}')
    path = tmp_path / name
    with path.open("w") as out:
        out.write('{"type":"FeatureCollection","features":[')
        out.write(",".join(feature % n for n in range(count)))
        out.write("]}")
    return path


def test_a_50_mb_geojson_of_440k_points_is_refused_at_once_without_reading_it(
    tmp_path: Path,
) -> None:
    path = _points_file(tmp_path, 440_000, "huge.geojson")
    assert path.stat().st_size > 45 * 2**20
    tracemalloc.start()
    started = time.perf_counter()
    message = refusal(path)
    took = time.perf_counter() - started
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert f"over the limit of {PLAN_LIMITS.max_bytes}" in message
    assert peak < 2**20 and took < 1.0


def test_a_file_within_the_size_limit_but_too_many_features_is_refused_before_parsing(
    tmp_path: Path,
) -> None:
    count = PLAN_LIMITS.max_containers // 3 + 1  # 4 containers each: over the bound
    path = _points_file(tmp_path, count, "many.geojson")
    assert path.stat().st_size <= PLAN_LIMITS.max_bytes
    tracemalloc.start()
    message = refusal(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    json.loads(path.read_text())
    _, parse_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert "more than" in message and "arrays and objects" in message
    assert peak < min(parse_peak, 5 * path.stat().st_size)  # text and skeleton, no tree


def test_a_50_mb_id_is_never_echoed(tmp_path: Path) -> None:
    huge = "i" * (PLAN_LIMITS.max_bytes - 200)
    message = refusal(write(tmp_path, "id.geojson", collection(point(8.0, 47.0, huge))))
    assert "characters)" in message  # cut, with its length


def test_auction_run_refuses_an_id_the_fleet_would_reject_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, "ids.geojson", collection(line("r" * 64)))
    started = time.perf_counter()
    assert main(["auction", "run", "--plan", str(path), "--drones", "2"]) == 2
    assert time.perf_counter() - started < 5.0  # not the auction's timeout
    err = capsys.readouterr().err
    assert "waypoint id <row>-<k>" in err and err.count("\n") == 1


def test_mission_start_refuses_a_bad_plan_before_reading_any_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, "deep.geojson", "[" * 5000)
    with pytest.raises(SystemExit) as exited:
        main(["mission", "start", str(path), "--config", str(tmp_path / "none.toml")])
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert "nested more than" in err and "nothing was sent" in err


def test_mission_start_refuses_a_mission_too_large_for_one_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    secret = tmp_path / "fleet.key"
    secret.write_text("s" * 32)
    secret.chmod(0o600)
    config = write(tmp_path, "operator.toml",
                   f'fleet_id = "f"\nfleet_secret_file = "{secret}"\n'
                   "[swarmlink]\nmax_payload = 65536\n")  # a fleet configured for small frames
    rows = "".join(f"waypoint-{n:05d},47.{n:06d},8.{n:06d},30\n" for n in range(MAX_WAYPOINTS))
    with pytest.raises(SystemExit) as exited:
        main(["mission", "start", str(write(tmp_path, "big.csv", rows)),
              "--config", str(config), "--wait", "0.1"])
    assert exited.value.code == 2
    assert "one message may carry" in capsys.readouterr().err


@pytest.mark.slow
def test_sim_refuses_a_bad_plan_before_starting_any_process(
    procs: ProcessGroup, tmp_path: Path
) -> None:
    path = write(tmp_path, "ids.geojson", collection(line("r" * 64)))
    proc = procs.start([sys.executable, "-m", "pvswarm", "sim", "--drones", "2",
                        "--plan", str(path), "--out", str(tmp_path / "out")])
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "waypoint id <row>-<k>" in stderr.decode()
    assert not (tmp_path / "out").exists()
