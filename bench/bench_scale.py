"""Scale: what the fleet's coordination costs as the plan and the fleet grow.

1. The knowledge base at the end of a mission (every pass assigned by one auction among 20
   drones and covered by one flight) for the 2 ha fixed-tilt example plant (the baseline)
   and the ~50 ha one, both at 3 cm/px with `thermal-640`: facts and bytes, the digest
   message, what one differing bucket's reply carries, what a differing meta bucket's reply
   carries under the spec rule against the rule before it (the whole spec), and the digests'
   cost after one new fact against computing them all afresh. *sans-IO*, seconds.
2. `pvswarm sim` flying the fixed-tilt plan with N = 4 (the baseline), 10 and 20 drones
   (real stubs, agents, MAVSDK, Zenoh and scoring): what each drone sent per wall minute on
   the link (messages, bytes and the heaviest types, from the agents' own counters), the
   knowledge base at the end, the run's wall time and the CPU it took (every process of the
   fleet), as figures and as ratios to N = 4.

`python -m bench bench_scale`; `PVSWARM_BENCH_QUICK=1` flies only N = 4 and 20. At the
speed-up (`SPEEDUP`) 10 drones complete here; 20 do not yet (README, *The fleet simulation*:
their runs end at `TIMEOUT_S`, and the figures say what they sent until then). The load
average is printed with each run (the machine is shared).
"""

from __future__ import annotations

import asyncio
import os
import resource
import tempfile
import time
from pathlib import Path
from typing import Any

import msgspec

from agent.kb.facts import (
    AssignmentFact,
    AuctionRecord,
    CoverageFact,
    DroneFact,
    Facts,
    MissionSpec,
)
from agent.kb.state import BUCKET_NAMES, MissionState
from agent.logs import configure_logging
from agent.messages import FactsReply, StateDigest
from agent.sync import reply_facts
from bench.bench_coverage import SETTINGS, THERMAL
from fleetsim.fleet import AgentSettings
from fleetsim.report import write_report
from fleetsim.runner import SimOptions, run_simulation
from ground.mission_plan import coverage_work
from survey.files import read_plant, write_json
from survey.planner import CoveragePlan, plan_coverage
from survey.synth import fixed_tilt_plant, large_plant

QUICK = bool(os.environ.get("PVSWARM_BENCH_QUICK"))
FLEETS = (4, 20) if QUICK else (4, 10, 20)
KB_DRONES = 20
SPEEDUP = 2.0
TIMEOUT_S = 600.0
TOP_TYPES = 4
REPEAT = 20


def _plan(name: str, doc: dict[str, Any], folder: Path) -> CoveragePlan:
    path = folder / f"{name}-plant.geojson"
    write_json(path, doc)
    return plan_coverage(read_plant(path), THERMAL, SETTINGS)


def ended_mission(plan: CoveragePlan) -> MissionState:
    """The merged knowledge at the end of a fault-free mission of `plan` by KB_DRONES drones."""
    work = coverage_work(plan)
    spec = MissionSpec.create("bench", "scale", 1.0, plan.altitude_m, work.targets,
                              coverage=work.coverage)
    state = MissionState(spec)
    drones = [str(i + 1) for i in range(KB_DRONES)]
    ids = [t.id for t in work.targets]
    state.merge(Facts(spec.mission_id, drones=tuple(DroneFact(d, 0) for d in drones),
                      auctions=(AuctionRecord("1/1/1", 1, "1", "start", tuple(drones),
                                              "d" * 64, 1.0),)))
    state.merge(Facts(spec.mission_id, assignments=tuple(
        AssignmentFact(w, drones[i % KB_DRONES], "1/1/1", 1, "1", 1, i // KB_DRONES)
        for i, w in enumerate(ids))))
    captures = {p.id: p.captures for p in spec.passes.values()}
    state.merge(Facts(spec.mission_id, coverage=tuple(
        CoverageFact(w, drones[i % KB_DRONES], "0-1", captures[w] // 5 + 1, 2.0,
                     ((0, captures[w] - 1),), ((0, captures[w] - 1),))
        for i, w in enumerate(ids))))
    return state


def _ms(action: Any) -> float:
    """CPU milliseconds per call (the machine is shared: wall time would count the others)."""
    started = time.process_time()
    for _ in range(REPEAT):
        action()
    return (time.process_time() - started) / REPEAT * 1000


def _frame_bytes(msg: Any) -> int:
    return len(msgspec.msgpack.encode(msg))


def knowledge_figures(plan: CoveragePlan) -> dict[str, float]:
    state = ended_mission(plan)
    facts = msgspec.structs.replace(state.facts(), spec=None)
    digest = StateDigest(state.mission_id, 1.0, state.digest(), state.bucket_digests())
    busiest = max((n for n in BUCKET_NAMES if n != "meta"),
                  key=lambda n: len(msgspec.msgpack.encode(state.facts([n]))))
    extra = iter(range(10**9))

    def one_fact_then_digests() -> None:
        w = next(iter(state.passes))
        state.merge(Facts(state.mission_id, coverage=(CoverageFact(
            w, "1", f"x{next(extra)}", 1, 3.0, ((0, 0),), ()),)))
        state.bucket_digests()
        state.digest()

    def all_afresh() -> None:
        fresh = MissionState(state.spec)
        fresh.merge(msgspec.structs.replace(state.facts(), spec=None))
        fresh.bucket_digests()
        fresh.digest()

    merge_only = _ms(lambda: MissionState(state.spec).merge(
        msgspec.structs.replace(state.facts(), spec=None)))
    return {
        "passes": len(state.passes),
        "captures": sum(p.captures for p in state.passes.values()),
        "spec_kb": _frame_bytes(state.spec) / 1024,
        "kb_facts": float(sum(len(facts.of_kind(k)) for k in
                              ("assignments", "coverage", "auctions", "drones"))),
        "kb_kb": _frame_bytes(facts) / 1024,
        "digest_b": float(_frame_bytes(digest)),
        "bucket_kb": _frame_bytes(FactsReply(facts=state.facts([busiest]))) / 1024,
        "meta_kb": _frame_bytes(FactsReply(facts=reply_facts(state, ["meta"]))) / 1024,
        "meta_before_kb": _frame_bytes(FactsReply(facts=state.facts(["meta"]))) / 1024,
        "digests_ms": _ms(one_fact_then_digests),
        "afresh_ms": max(0.0, _ms(all_afresh) - merge_only),
    }


def print_knowledge(folder: Path) -> None:
    small = knowledge_figures(_plan("fixed-tilt", fixed_tilt_plant(), folder))
    large = knowledge_figures(_plan("large", large_plant(), folder))
    print(f"knowledge base at the end of a mission ({KB_DRONES} drones, one flight a pass):")
    rows = [
        ("passes", "passes", "{:.0f}"), ("captures", "captures", "{:.0f}"),
        ("mission spec (KiB, sent once)", "spec_kb", "{:.1f}"),
        ("facts", "kb_facts", "{:.0f}"), ("facts (KiB)", "kb_kb", "{:.1f}"),
        ("StateDigest (B, every 2 s)", "digest_b", "{:.0f}"),
        ("reply to one differing bucket (KiB)", "bucket_kb", "{:.2f}"),
        ("reply to a differing meta bucket (KiB)", "meta_kb", "{:.2f}"),
        ("  the same before the spec rule (KiB)", "meta_before_kb", "{:.2f}"),
        ("digests after one new fact (ms)", "digests_ms", "{:.2f}"),
        ("  all digests afresh, as before (ms)", "afresh_ms", "{:.2f}"),
    ]
    print(f"  {'':42s} {'2 ha (baseline)':>16s} {'50 ha':>10s} {'ratio':>8s}")
    for label, key, fmt in rows:
        ratio = large[key] / small[key] if small[key] else float("nan")
        print(f"  {label:42s} {fmt.format(small[key]):>16s} {fmt.format(large[key]):>10s} "
              f"{ratio:7.1f}x")


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


async def fly(drones: int, plan: CoveragePlan, folder: Path) -> dict[str, Any]:
    work = coverage_work(plan)
    options = SimOptions(
        drones=drones, waypoints=work.targets, out=folder / f"sim-{drones}", speedup=SPEEDUP,
        altitude_m=plan.altitude_m, timeout_s=TIMEOUT_S,
        agents=AgentSettings(camera_model=plan.camera), name=f"scale {drones}",
        coverage=work.coverage, plan=plan)
    load = os.getloadavg()[0]
    cpu = _cpu_s()
    started = time.monotonic()
    run = await run_simulation(options)
    summary = write_report(run, plan=plan)
    summary["bench_wall_s"] = time.monotonic() - started
    summary["bench_cpu_s"] = _cpu_s() - cpu
    summary["bench_load"] = load
    return summary


def print_fleet(rows: dict[int, dict[str, Any]]) -> None:
    base = rows[min(rows)]
    print(f"pvswarm sim, fixed-tilt plant at 3 cm/px, speed-up {SPEEDUP:g} "
          f"(ratios to N = {min(rows)}):")
    for drones, s in rows.items():
        def ratio(key: str, s: dict[str, Any] = s) -> str:
            return (f"{s[key] / base[key]:4.2f}x" if s.get(key) and base.get(key) else "  - ")
        print(f"  N={drones:2d}: {s['outcome']}, coverage {s.get('coverage_fraction')}, "
              f"{s['waypoints_inspected']}/{s['waypoints_total']} passes, mission "
              f"{s['mission_time_s']:.0f} s, run {s['bench_wall_s']:.0f} s wall, "
              f"CPU {s['bench_cpu_s']:.0f} s ({s['bench_cpu_s'] / s['bench_wall_s']:.2f} "
              f"cores), load average {s['bench_load']:.1f} at start")
        print(f"        per drone per wall minute: {s['messages_per_drone_min']} messages "
              f"({ratio('messages_per_drone_min')}), "
              f"{(s['bytes_per_drone_min'] or 0) / 1024:.1f} KiB "
              f"({ratio('bytes_per_drone_min')}); knowledge base {s['kb_facts']} facts, "
              f"{s['kb_bytes'] / 1024:.1f} KiB ({ratio('kb_bytes')})")
        heaviest = list(sorted(s["link_by_type"].items(),
                               key=lambda kv: -kv[1]["bytes_per_drone_min"]))[:TOP_TYPES]
        print("        heaviest: " + ", ".join(
            f"{name} {t['messages_per_drone_min']:g}/min {t['bytes_per_drone_min'] / 1024:.1f} "
            f"KiB/min" for name, t in heaviest))


async def run_fleets(folder: Path) -> dict[int, dict[str, Any]]:
    plan = _plan("fixed-tilt", fixed_tilt_plant(), folder)
    return {n: await fly(n, plan, folder) for n in FLEETS}


def main() -> None:
    one, five, fifteen = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {one:.1f} / {five:.1f} / "
          f"{fifteen:.1f}; {THERMAL.name} at {SETTINGS.gsd_m * 100:g} cm/px")
    configure_logging("console", "ERROR")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print_knowledge(folder)
        print_fleet(asyncio.run(run_fleets(folder)))


if __name__ == "__main__":
    main()
