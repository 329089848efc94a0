"""What `pvswarm sim` shows: a live table while the mission runs, then the result."""

from __future__ import annotations

from types import TracebackType
from typing import Any

from rich.console import Console
from rich.live import Live
from rich.progress_bar import ProgressBar
from rich.table import Table

from fleetsim.runner import SimProgress


def drone_table(rows: dict[str, tuple[str, int, int, float]], title: str) -> Table:
    """One row per drone: state, battery and a bar of inspected / (inspected + assigned)."""
    table = Table(title=title, expand=False)
    for column in ("drone", "state", "battery", "inspected", "progress"):
        table.add_column(column)
    for drone_id in sorted(rows, key=lambda d: (len(d), d)):
        state, inspected, assigned, battery = rows[drone_id]
        total = inspected + assigned
        table.add_row(
            drone_id, state, f"{battery:.0f} %", f"{inspected}/{total}",
            ProgressBar(total=max(total, 1), completed=inspected, width=24),
        )
    return table


class SimView:
    """A rich Live table on stderr; silent when disabled (e.g. with --json)."""

    def __init__(self, enabled: bool) -> None:
        self.console = Console(stderr=True)
        self.enabled = enabled
        self._live: Live | None = None

    def __enter__(self) -> SimView:
        if self.enabled:
            self._live = Live(console=self.console, refresh_per_second=4, transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._live is not None:
            self._live.__exit__(exc_type, exc, tb)
            self._live = None

    def update(self, progress: SimProgress) -> None:
        if self._live is None:
            return
        title = (f"mission {progress.mission_s:6.0f} s (simulated) — "
                 f"{progress.done}/{progress.total} waypoints done")
        table = drone_table(progress.drones, title)
        if progress.events:
            table.caption = "faults: " + "; ".join(
                f"{e.description} at {e.mission_s:.0f} s" for e in progress.events)
        self._live.update(table)

    def print_summary(self, summary: dict[str, Any]) -> None:
        out = Console()
        verdict = {"complete": "[green]complete[/]", "stranded": "[yellow]stranded[/]"}.get(
            summary["outcome"], f"[red]NOT complete ({summary['outcome']})[/]")
        out.print(f"\nMission {verdict}: {summary['waypoints_inspected']}/"
                  f"{summary['waypoints_total']} waypoints inspected, "
                  f"{summary['waypoints_duplicated']} duplicated, "
                  f"{summary['waypoints_failed']} failed, "
                  f"{summary['waypoints_stranded']} stranded, {summary['auctions']} auctions")
        if summary["stranded"]:
            why = next(iter(summary["stranded"].values()))
            out.print(f"Stranded: {', '.join(summary['stranded'])} — {why}; "
                      f"waiting for {summary['unblock']}")
        for skipped in summary["faults_skipped"]:
            out.print(f"Fault {skipped['fault']} skipped: {skipped['why']}")
        out.print(f"Mission time {summary['mission_time_s']} s simulated "
                  f"({summary['wall_time_s']} s wall at {summary['speedup']:g}x); "
                  f"total distance {summary['total_distance_m']} m, "
                  f"makespan {summary['makespan_m']} m")
        for key, label in (("detection_latency_s", "failure detected after"),
                           ("recovery_latency_s", "all its rows with survivors after")):
            for drone, seconds in summary[key].items():
                grace = summary["recovery_grace_s"].get(drone) if key.startswith("rec") else 0
                held = f" (of which {grace:g} s grace)" if grace else ""
                out.print(f"Drone {drone} lost: {label} {seconds:.2f} s (wall){held}")
        if summary["recovery_latency_s"] and summary["partition_policy"] == "conservative":
            out.print(f"  (conservative partition policy: a lost drone keeps its route for "
                      f"{summary['partition_grace_s']:g} s simulated, "
                      f"{summary['partition_grace_s'] / summary['speedup']:g} s wall here, in "
                      f"case it is only out of radio range; --partition-policy optimistic "
                      f"re-auctions at once)")
        for merge in summary.get("partition_merges", []):
            groups = " | ".join(",".join(g) for g in merge["groups"])
            if merge["healed_mission_s"] is None:
                end = "never healed"
            elif merge["merged_after_s"] is None:
                end = "healed"
            else:
                end = f"one digest {merge['merged_after_s']} s (wall) after the heal"
            out.print(f"Partition {groups}: {merge['merge_conflicts']} merge conflicts, {end}")
        equal = "[green]all equal[/]" if summary["knowledge_bases_equal"] else "[red]differ[/]"
        out.print(f"Knowledge bases: {equal}, {summary['kb_facts']} facts "
                  f"({summary['kb_bytes'] / 1024:.1f} KiB)")
        if summary["messages_per_drone_min"] is not None:
            top = ", ".join(f"{name} {t['bytes_per_drone_min'] / 1024:.1f}"
                            for name, t in list(summary["link_by_type"].items())[:4])
            out.print(f"SwarmLink per drone per wall minute: "
                      f"{summary['messages_per_drone_min']:g} messages, "
                      f"{summary['bytes_per_drone_min'] / 1024:.1f} KiB (KiB: {top})")
        table = Table(title="per drone")
        for column in ("drone", "state", "assigned", "inspected", "distance", "site",
                       "landed off pad"):
            table.add_column(column)
        for drone_id, row in summary["per_drone"].items():
            offset = row["landing_offset_m_max"]
            table.add_row(drone_id, row["state"], str(row["assigned"]), str(row["inspected"]),
                          f"{row['distance_m']:.0f} m", row["site"],
                          "-" if offset is None else f"{offset:.1f} m")
        out.print(table)
        out.print(f"Report: {summary['summary']}\nMap:    {summary['map']}\n"
                  f"Captures: {summary['captures']}")
