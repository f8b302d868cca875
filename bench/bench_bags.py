"""Bag writing: write rate (messages/s) with zstd and without compression, and the no-loss check.

    python -m bench.bench_bags [--quick]   # this section only
    python -m bench.run --only bags        # as a section of bench/RESULTS.md

No-loss: 10 topics at 1 kHz for 60 s = 600,000 messages written as fast as possible (log times
1 ms apart per topic), then counted back from the MCAP summary and by reading every message.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from tire_start_ros.bags import BagReader, BagWriter
from tire_start_ros.node.messages import make_message, message_cdr

T0 = 1_700_000_000_000_000_000


def _payloads() -> dict[str, Any]:
    from rclpy.serialization import serialize_message

    wrench = make_message("wheel/force", 123.4, T0)
    return {"Float64 CDR bytes": serialize_message(make_message("vehicle/speed", 1.5, T0)),
            "WrenchStamped CDR bytes": serialize_message(wrench),
            "WrenchStamped object (serialised per message, message_cdr)": wrench}


def write_rate(tmp: Path, compression: str, payload: Any, n: int) -> tuple[float, int]:
    """(messages per second, file bytes) for n messages on 10 topics at 1 kHz log time."""
    path = tmp / f"rate_{compression}_{time.perf_counter_ns()}"
    with BagWriter(path, compression=compression) as w:
        names = [w.add_topic(f"bench/t{k}", "geometry_msgs/msg/WrenchStamped") for k in range(10)]
        write = w.write
        raw = isinstance(payload, bytes)  # else a message object, serialised per write (as a node would)
        t = time.perf_counter()
        for i in range(n // 10):
            log = T0 + i * 1_000_000
            for name in names:
                write(name, payload if raw else message_cdr(payload), log)
        w.close()
        dt = time.perf_counter() - t
    size = sum(p.stat().st_size for p in path.iterdir())
    shutil.rmtree(path)
    return n / dt, size


def no_loss(tmp: Path, seconds: int, compression: str = "zstd") -> dict[str, Any]:
    from rclpy.serialization import serialize_message

    path = tmp / f"noloss_{compression}"
    n_in = 0
    t = time.perf_counter()
    with BagWriter(path, compression=compression) as w:
        names = [w.add_topic(f"bench/t{k}", "geometry_msgs/msg/WrenchStamped") for k in range(10)]
        msg = make_message("wheel/force", 0.0, T0)
        for i in range(seconds * 1000):
            log = T0 + i * 1_000_000
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(log, 1_000_000_000)
            msg.wrench.force.z = float(i)
            data = serialize_message(msg)
            for name in names:
                w.write(name, data, log)
                n_in += 1
    dt = time.perf_counter() - t
    r = BagReader(path)
    counted = r.message_count
    t = time.perf_counter()
    read = sum(1 for _ in r.raw_messages())
    t_read = time.perf_counter() - t
    size = sum(p.stat().st_size for p in path.iterdir())
    shutil.rmtree(path)
    return {"in": n_in, "summary": counted, "read": read, "seconds": dt, "read_seconds": t_read,
            "size": size, "bag_seconds": seconds}


def paced(tmp: Path, seconds: float) -> dict[str, Any]:
    """10 topics at 1 kHz in real time (log time = wall clock), one writer thread."""
    from rclpy.serialization import serialize_message

    path = tmp / "paced"
    data = serialize_message(make_message("wheel/force", 1.0, T0))
    n_in = 0
    worst_lag = 0.0
    with BagWriter(path) as w:
        names = [w.add_topic(f"bench/t{k}", "geometry_msgs/msg/WrenchStamped") for k in range(10)]
        start = time.monotonic()
        for i in range(int(seconds * 1000)):
            due = start + i * 1e-3
            now = time.monotonic()
            if now < due:
                time.sleep(due - now)
            else:
                worst_lag = max(worst_lag, now - due)
            log = time.time_ns()
            for name in names:
                w.write(name, data, log)
                n_in += 1
    counted = BagReader(path).message_count
    shutil.rmtree(path)
    return {"in": n_in, "written": counted, "worst_lag_ms": worst_lag * 1e3}


def run(quick: bool = False) -> dict[str, Any]:
    n = 50_000 if quick else 300_000
    tmp = Path(tempfile.mkdtemp(prefix="bench_bags_"))
    try:
        rows = []
        rates: dict[tuple[str, str], float] = {}
        for label, payload in _payloads().items():
            for comp in ("zstd", "none"):
                rate, size = write_rate(tmp, comp, payload, n)
                rates[(label, comp)] = rate
                rows.append([label, comp, f"{rate:,.0f}", f"{size / n:.1f}"])
        seconds = 6 if quick else 60
        nl = no_loss(tmp, seconds)
        checks = [
            {"goal": f"no loss: 10 topics at 1 kHz for {seconds} s ({nl['in']:,} messages): count in = "
                     "count written (summary and full read)",
             "value": f"in {nl['in']:,}, summary {nl['summary']:,}, read back {nl['read']:,}",
             "passed": nl["in"] == nl["summary"] == nl["read"]},
            {"goal": "the writer keeps up with 10 kHz (10 topics at 1 kHz), serialisation included",
             "value": f"{nl['in']:,} messages in {nl['seconds']:.1f} s = {nl['in'] / nl['seconds']:,.0f} "
                      f"msg/s ({nl['bag_seconds'] / nl['seconds']:.1f}× real time)",
             "passed": nl["seconds"] < nl["bag_seconds"]},
        ]
        notes = [f"Bag of the no-loss run: {nl['size'] / 1e6:.1f} MB (zstd); reading back all "
                 f"{nl['read']:,} raw messages took {nl['read_seconds']:.1f} s "
                 f"({nl['read'] / nl['read_seconds']:,.0f} msg/s)."]
        if not quick:
            pc = paced(tmp, 15.0)
            checks.append({"goal": "paced real-time run: 10 topics at 1 kHz for 15 s, log time = wall clock, "
                                   "nothing lost",
                           "value": f"in {pc['in']:,}, written {pc['written']:,}, worst lag "
                                    f"{pc['worst_lag_ms']:.1f} ms",
                           "passed": pc["in"] == pc["written"]})
        else:
            checks.append({"goal": "paced real-time run (full run only)", "value": "skipped in --quick",
                           "passed": None})
        return {
            "title": "Bags: write rate and no-loss recording",
            "description": "BagWriter (mcap 1.x Python writer, chunks closed every second of log time, "
                           "10 topics) in one thread; rate = messages / wall time including close().",
            "tables": [{"caption": f"Write rate, {n:,} messages", "header":
                        ["payload", "compression", "messages/s", "bytes/message on disk"], "rows": rows}],
            "checks": checks,
            "notes": notes,
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
