"""The sim's wait for a quiet machine before a large fleet's mission (`fleetsim.quiet`)."""

from __future__ import annotations

from pathlib import Path

from fleetsim.quiet import CpuTimes, QuietMeter, idle_share, read_cpu_times


def test_a_window_counts_as_quiet_only_with_enough_idle_time() -> None:
    meter = QuietMeter(idle=0.25)
    assert not meter.observe(CpuTimes(total=1000, idle=100)), "one reading is no window"
    assert not meter.observe(CpuTimes(total=1100, idle=110)), "10 % idle is busy"
    assert meter.last_share == 0.1
    assert meter.observe(CpuTimes(total=1200, idle=140)), "30 % idle is quiet"
    assert not meter.observe(CpuTimes(total=1200, idle=140)), "no time passed: no verdict"


def test_a_machine_that_cannot_be_measured_is_not_waited_for(tmp_path: Path) -> None:
    assert read_cpu_times(tmp_path / "missing") is None
    garbled = tmp_path / "stat"
    garbled.write_text("intr 1 2 3\n")
    assert read_cpu_times(garbled) is None
    assert QuietMeter().observe(None)


def test_proc_stat_is_read_as_total_and_idle_plus_iowait(tmp_path: Path) -> None:
    stat = tmp_path / "stat"
    stat.write_text("cpu  10 2 30 400 5 6 7 8 0 0\ncpu0 1 1 1 1 1 1 1 1 0 0\n")
    times = read_cpu_times(stat)
    assert times == CpuTimes(total=468, idle=405)
    assert idle_share(CpuTimes(0, 0), CpuTimes(200, 50)) == 0.25
