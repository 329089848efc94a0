"""FrameSender: lone frames are put from the caller, bursts go through the thread, order holds."""

from __future__ import annotations

import threading
import time

import pytest

from swarmlink.sender import FrameSender


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Recorder:
    """A put that records each frame and the thread that put it, advancing the clock by `cost_s`."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.frames: list[bytes] = []
        self.threads: list[str] = []
        self.cost_s = 0.0
        self.done = threading.Condition()

    def put(self, frame: bytes) -> None:
        self.clock.now += self.cost_s
        with self.done:
            self.frames.append(frame)
            self.threads.append(threading.current_thread().name)
            self.done.notify_all()

    def wait_for(self, count: int) -> None:
        with self.done:
            assert self.done.wait_for(lambda: len(self.frames) >= count, 5), self.frames


def drained(sender: FrameSender) -> None:
    """Wait until the thread has finished every frame handed to it."""
    deadline = time.monotonic() + 5
    while sender.depth() and time.monotonic() < deadline:
        time.sleep(0.001)
    assert sender.depth() == 0


def make(clock: Clock, recorder: Recorder, **kw: float) -> FrameSender:
    return FrameSender(recorder.put, lambda exc: None, drain_s=1.0, clock=clock, **kw)


def test_spaced_frames_are_put_directly_from_the_caller() -> None:
    clock = Clock()
    recorder = Recorder(clock)
    sender = make(clock, recorder)
    for i in range(3):
        sender.send(b"%d" % i)
        clock.now += 0.01
    sender.close(5)
    assert recorder.frames == [b"0", b"1", b"2"]
    assert set(recorder.threads) == {threading.current_thread().name}
    assert sender.direct_puts == 3 and sender.threaded_puts == 0


def test_a_burst_goes_to_the_thread_from_its_second_frame_and_keeps_its_order() -> None:
    clock = Clock()
    recorder = Recorder(clock)
    sender = make(clock, recorder)
    for i in range(50):
        sender.send(b"%d" % i)  # the clock stands still: one burst
    recorder.wait_for(50)
    sender.close(5)
    assert recorder.frames == [b"%d" % i for i in range(50)]
    assert recorder.threads[0] == threading.current_thread().name
    assert set(recorder.threads[1:]) == {"swarmlink-send"}


def test_after_the_thread_has_put_a_lone_frame_waits_for_the_drain_time() -> None:
    clock = Clock()
    recorder = Recorder(clock)
    sender = make(clock, recorder)
    sender.send(b"a")
    sender.send(b"b")  # same instant: a burst, to the thread
    drained(sender)
    clock.now += 0.5  # lone, but the thread put only 0.5 s ago (drain_s is 1 s)
    sender.send(b"c")
    drained(sender)
    clock.now += 1.5
    sender.send(b"d")
    recorder.wait_for(4)
    sender.close(5)
    assert recorder.frames == [b"a", b"b", b"c", b"d"]
    me = threading.current_thread().name
    assert recorder.threads == [me, "swarmlink-send", "swarmlink-send", me]


def test_a_slow_direct_put_suspends_direct_puts() -> None:
    clock = Clock()
    recorder = Recorder(clock)
    slow: list[float] = []
    sender = FrameSender(recorder.put, lambda exc: None, drain_s=1.0, clock=clock,
                         slow_put_s=0.005, suspend_s=30.0, on_slow_put=slow.append)
    recorder.cost_s = 0.02
    sender.send(b"slow")
    recorder.cost_s = 0.0
    clock.now += 10.0
    sender.send(b"suspended")
    drained(sender)
    clock.now += 31.0
    sender.send(b"direct again")
    sender.close(5)
    me = threading.current_thread().name
    assert recorder.threads == [me, "swarmlink-send", me]
    assert slow == [pytest.approx(0.02)] and sender.slow_direct_puts == 1


def test_a_failing_put_costs_that_frame_and_is_reported() -> None:
    errors: list[BaseException] = []
    sent: list[bytes] = []

    def put(frame: bytes) -> None:
        if frame == b"bad":
            raise RuntimeError("link gone")
        sent.append(frame)

    clock = Clock()
    sender = FrameSender(put, errors.append, drain_s=1.0, clock=clock)
    for frame in (b"bad", b"good"):
        sender.send(frame)
        clock.now += 0.01
    sender.close(5)
    assert sent == [b"good"] and [str(e) for e in errors] == ["link gone"]
