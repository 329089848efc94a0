"""Ordered frame sending that never lets a blocking Zenoh put stall the event loop for long.

Under CongestionControl.BLOCK a put waits while Zenoh's transmit queue is full
(a burst, or a stalled peer until its lease expires). Frames therefore go
through one sender thread, which keeps them in order. A thread hop costs tens of
microseconds of latency, though, so a lone frame is put directly from the event
loop when that cannot wait behind anything: no frame is queued or being put by
the thread, the thread's last put is older than `drain_s` (the lease: by then
the queues a burst filled have drained or the link is gone), and the previous
frame is older than `burst_gap_s` (a burst goes to the thread from its second
frame on). A direct put slower than `slow_put_s` suspends direct puts for
`suspend_s`. Measured in bench/bench_swarmlink.py.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable

ErrorHook = Callable[[BaseException], None]


class FrameSender:
    """Puts frames with `put` in submission order, from the loop or from its own thread."""

    def __init__(
        self,
        put: Callable[[bytes], None],
        on_error: ErrorHook,
        *,
        drain_s: float,
        direct: bool = True,
        burst_gap_s: float = 0.0002,
        slow_put_s: float = 0.005,
        suspend_s: float = 30.0,
        on_slow_put: Callable[[float], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._put = put
        self._on_error = on_error
        self._direct = direct
        self._drain_s = drain_s
        self._burst_gap_s = burst_gap_s
        self._slow_put_s = slow_put_s
        self._suspend_s = suspend_s
        self._on_slow_put = on_slow_put
        self._clock = clock
        self._queue: queue.SimpleQueue[bytes | None] = queue.SimpleQueue()
        self._submitted = 0  # written by the caller's thread only
        self._completed = 0  # written by the sender thread only
        self._thread_put_at = -math.inf
        self._last_send = -math.inf
        self._direct_after = -math.inf
        self.direct_puts = 0
        self.slow_direct_puts = 0
        self._thread = threading.Thread(target=self._run, name="swarmlink-send", daemon=True)
        self._thread.start()

    @property
    def threaded_puts(self) -> int:
        return self._completed

    def depth(self) -> int:
        """Frames handed to the thread and not yet put."""
        return self._submitted - self._completed

    def send(self, frame: bytes) -> None:
        now = self._clock()
        lone = now - self._last_send >= self._burst_gap_s
        self._last_send = now
        if (
            self._direct
            and lone
            and self._submitted == self._completed
            and now >= self._direct_after
            and now - self._thread_put_at >= self._drain_s
        ):
            self._put_direct(frame, now)
            return
        self._submitted += 1
        self._queue.put(frame)

    def _put_direct(self, frame: bytes, started: float) -> None:
        try:
            self._put(frame)
        except Exception as exc:
            self._on_error(exc)
        self.direct_puts += 1
        took = self._clock() - started
        if took > self._slow_put_s:
            self.slow_direct_puts += 1
            self._direct_after = self._clock() + self._suspend_s
            if self._on_slow_put is not None:
                self._on_slow_put(took)

    def _run(self) -> None:
        while (frame := self._queue.get()) is not None:
            try:
                self._put(frame)
            except Exception as exc:  # a failed put costs that frame, not the thread
                self._on_error(exc)
            self._thread_put_at = self._clock()
            self._completed += 1

    def close(self, timeout_s: float) -> None:
        """Put what is queued (within `timeout_s`), then end the thread."""
        self._queue.put(None)
        self._thread.join(timeout_s)
