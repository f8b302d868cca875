"""The ``record`` parameter: every subscribed and published message into a rosbag2 MCAP bag.

The bag itself is :class:`tire_start_ros.bags.writer.BagWriter` (shared with ``tire-start record``).
Callbacks only append CDR bytes to a deque; a background thread writes them in batches every
``BATCH_PERIOD_S`` (one wake-up per batch rather than per message, so the thread takes the GIL
from the callbacks rarely), and chunk compression never runs in a callback. :meth:`close` writes
what is left and finalises the bag (idempotent).

The queue is bounded (``max_backlog`` items, one per input message or per sample's outputs): when
the disk or the thread cannot keep up, the newest messages are not recorded and counted
(``dropped``, on /diagnostics), and what is queued and already written is kept. An unbounded queue
would instead grow until the process runs out of memory and the whole bag is lost.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

from tire_start_ros.bags.writer import BagWriteError, BagWriter

BATCH_PERIOD_S = 0.01
# About 100 MB of queued CDR at most: 50 s of a 1 kHz node's messages (2 items per sample) behind
# the disk before anything is dropped (an assumption: a stall longer than that is a failure).
MAX_BACKLOG = 100_000


class Recorder:
    def __init__(self, path: str, logger: Any = None, max_backlog: int = MAX_BACKLOG) -> None:
        if max_backlog < 1:
            raise ValueError(f"max_backlog must be at least 1, got {max_backlog}")
        self.writer = BagWriter(path)
        self.path = path
        self._logger = logger
        self._queue: deque = deque()
        self.max_backlog = max_backlog
        self._stop = threading.Event()
        self.error: str | None = None
        self.written = 0
        self.dropped = 0  # messages not recorded because the backlog was full
        # Messages at log time 0: with use_sim_time the node's clock reads 0 until the first /clock.
        # Written there they made a bag "56 years long" that a player then waits through (found from
        # outside); they are counted instead.
        self.before_clock = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="suspension-recorder", daemon=True)
        self._thread.start()

    def add_topic(self, name: str, type_name: str, qos: Any = None) -> str | None:
        """Register a topic (also while recording: the node's inputs at their first message);
        None once the bag has failed (the failure stays the one reported)."""
        if self.error is not None:
            return None
        try:
            return self.writer.add_topic(name, type_name, qos)
        except BagWriteError as exc:
            self.error = str(exc)
            if self._logger is not None:
                self._logger.error(f"recording stopped: {exc}")
            return None

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        if self._admit(1, log_time_ns):
            self._queue.append((topic, data, log_time_ns))

    def write_many(self, messages: list[tuple[str, bytes]], log_time_ns: int) -> None:
        """One sample's outputs (topic, CDR) sharing a log time, written under one writer lock."""
        if self._admit(len(messages), log_time_ns):
            self._queue.append((messages, log_time_ns))

    def _admit(self, n: int, log_time_ns: int) -> bool:
        """Whether n messages at this log time may be queued; the ones refused are counted."""
        if self._closed:
            return False
        if log_time_ns == 0:  # sim time before the first /clock: no time to log them at
            self.before_clock += n
            return False
        if len(self._queue) >= self.max_backlog:
            self._drop(n)
            return False
        return True

    def _drop(self, n: int) -> None:
        if self.dropped == 0 and self._logger is not None:
            self._logger.warning(f"recording behind: backlog full ({self.max_backlog} items), the newest "
                                 "messages are not recorded (counted on /diagnostics)")
        self.dropped += n

    def _drain(self) -> None:
        q = self._queue
        write, write_many = self.writer.write, self.writer.write_many
        while q:
            item = q.popleft()
            if self.error is not None:
                continue
            try:
                if len(item) == 2:
                    write_many(*item)
                    self.written += len(item[0])
                else:
                    write(*item)
                    self.written += 1
            except (BagWriteError, ValueError) as exc:
                self.error = str(exc)
                if self._logger is not None:
                    self._logger.error(f"recording stopped: {exc}")

    def _run(self) -> None:
        while not self._stop.wait(BATCH_PERIOD_S):
            self._drain()
        self._drain()

    @property
    def backlog(self) -> int:
        return len(self._queue)

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Write what is queued, then finish the MCAP summary and metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join()
        try:
            self.writer.close()
        except BagWriteError as exc:
            self.error = str(exc)
