"""suspension_node under load, side by side with a plain rclpy relay (bench/relay_node.py).

    python -m bench.bench_node [--quick]          # this section, printed as JSON
    python -m bench.bench_node corners [SECONDS] [ROUNDS]   # four corners: nodes vs relays
    python -m bench.bench_node ceiling [SECONDS] [RATES [PRIO]]  # one node vs one relay (and the floor)
    python -m bench.bench_node tail [RUNS] [SECONDS] [NODE_PRIO [HARNESS_PRIO]]  # 1 kHz, SCHED_FIFO prios
    python -m bench.run --only node               # as a section of bench/RESULTS.md

Every run starts a fresh graph: the nodes under test (suspension_node through the `ros2 run`
lookup, or the relay), a driver process publishing ``<ns>/wheel/force`` for every namespace at a
fixed rate, and a listener process on ``<ns>/suspension/tire_wrench`` (and ``suspension/x1`` in
the single-node runs). The node and the relay run alternately, round by round, so both meet the
same machine; their ratios are per round. Times are CLOCK_REALTIME in all processes.

- one node: the adverse preset, default QoS, ``record`` on; four corners: the launch file's graph
  (``tire_start_ros.node.vehicle.corner_nodes`` with msg_config/vehicle.yaml and a record_dir),
  each corner at the rate. The relay: ``rclpy.spin``, republish each sample once. The floor
  (four corners only, bench/floor_node.py): the node's executor and its five per-sample outputs
  published raw, with no model and no recording: what the contract's outputs cost in rclpy.
- drops: samples sent minus samples the node received (its own bag's /wheel/force count) or the
  relay received (its own count).
- latency: receive time of the sample's tire_wrench at the listener (it carries the sample stamp)
  minus the driver's send time of that stamp; the node publishes it after x1 and x2, so it is the
  later of the two. ``x1``: the k-th x1 matched with the k-th tire_wrench (single node only).
- CPU: utime + stime of each tested process over the streaming window, as a share of one core;
  for the node also per thread (executor, recorder, DDS threads).
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
GOAL_P99_MS = 2.0
GOAL_CPU = 0.50
RATES = (1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0, 8000.0, 10000.0)
CORNERS = ("front_left", "front_right", "rear_left", "rear_right")
# The yardsticks beside the node: the plain relay (the issue's) and the floor of the node's outputs
PLAIN = {"relay": "bench.relay_node", "floor": "bench.floor_node"}
LOOKUP = ("import os\nfrom ament_index_python.packages import get_package_prefix\n"
          "print(os.path.join(get_package_prefix('tire_start_ros'), 'lib', 'tire_start_ros'))\n")
# geometry_msgs/WrenchStamped, frame_id "": encapsulation, stamp, frame length 1, "\0", pad, 6 doubles
_WRENCH_CDR = struct.Struct("<4siII1s3x6d")
_ENCAPS = b"\x00\x01\x00\x00"
_STAMP = struct.Struct("<iI")


# ----------------------------------------------------------------------------- child processes

def _driver(rate: float, duration: float, stamps: str, namespaces: list[str], out: str, ready: str) -> None:
    """Publish wheel/force in every namespace at ``rate``; send times to ``out``."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import qos_profile_sensor_data

    rclpy.init()
    node = rclpy.create_node(f"bench_driver_{os.getpid()}")
    pubs = [node.create_publisher(WrenchStamped, f"{ns}/wheel/force", qos_profile_sensor_data)
            for ns in namespaces]
    deadline = time.monotonic() + 60
    while any(p.get_subscription_count() == 0 for p in pubs) or not os.path.exists(ready):
        if time.monotonic() > deadline:
            raise SystemExit("driver: the nodes or the listener did not come up")
        time.sleep(0.01)
    time.sleep(0.5)  # let discovery settle both ways
    n_total = int(rate * duration)
    period = 1.0 / rate
    period_ns = int(round(1e9 / rate))
    t0_ns = time.time_ns()
    start = time.perf_counter()
    send = [[0] * n_total for _ in pubs]
    stamp_of = [0] * n_total
    pack = _WRENCH_CDR.pack
    publishers = [p.publish for p in pubs]
    n = 0
    while n < n_total:
        due = start + n * period
        wait = due - time.perf_counter()
        if wait > 0:
            time.sleep(wait)  # no busy-wait: the driver must not take a core from the nodes
        now = time.time_ns()
        s = t0_ns + n * period_ns if stamps == "grid" else now
        sec, nsec = divmod(s, 1_000_000_000)
        data = pack(_ENCAPS, sec, nsec, 1, b"\x00", 0.0, 0.0, 1000.0 if (n // 500) % 2 else -1000.0,
                    0.0, 0.0, 0.0)  # a square wave, pre-serialised: the driver stays cheap
        for i, publish in enumerate(publishers):
            send[i][n] = time.time_ns()
            publish(data)
        stamp_of[n] = s
        n += 1
    elapsed = time.perf_counter() - start
    Path(out).write_text(json.dumps({"send_ns": send, "stamp_ns": stamp_of, "elapsed_s": elapsed}))
    node.destroy_node()
    rclpy.try_shutdown()


def _listener(out: str, ready: str, stop: str, namespaces: list[str], with_x1: bool) -> None:
    """Receive tire_wrench (and x1) of every namespace; receive times and stamps to ``out``."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    rclpy.init()
    node = rclpy.create_node(f"bench_listener_{os.getpid()}")
    qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    got: dict[str, dict[str, list[int]]] = {}
    subs = []
    unpack = _STAMP.unpack_from
    for ns in namespaces:
        rec: dict[str, list[int]] = {"x1_recv_ns": [], "wrench_recv_ns": [], "wrench_stamp_ns": []}
        got[ns] = rec

        def on_wrench(data: bytes, r: dict = rec) -> None:  # raw CDR: the listener stays cheap
            r["wrench_recv_ns"].append(time.time_ns())
            sec, nsec = unpack(data, 4)
            r["wrench_stamp_ns"].append(sec * 1_000_000_000 + nsec)

        subs.append(node.create_subscription(WrenchStamped, f"{ns}/suspension/tire_wrench", on_wrench, qos,
                                             raw=True))
        if with_x1:
            subs.append(node.create_subscription(
                Float64, f"{ns}/suspension/x1", lambda data, r=rec: r["x1_recv_ns"].append(time.time_ns()),
                qos, raw=True))
    deadline = time.monotonic() + 60
    while any(s.get_publisher_count() == 0 for s in subs):
        if time.monotonic() > deadline:
            raise SystemExit("listener: the outputs have no publisher")
        rclpy.spin_once(node, timeout_sec=0.05)
    Path(ready).write_text("ready")
    executor = EventsExecutor()  # the cheapest receive path: the listener shares the CPU
    executor.add_node(node)
    while not os.path.exists(stop):
        executor.spin_once(timeout_sec=0.05)
    Path(out).write_text(json.dumps(got))
    node.destroy_node()
    rclpy.try_shutdown()


# ----------------------------------------------------------------------------- orchestration

def _cpu_ticks(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime, stime (fields 14, 15)


def _thread_ticks(pid: int) -> dict[str, int]:
    """utime + stime per thread name (threads of one name summed) of a process."""
    ticks: dict[str, int] = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return ticks
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                text = f.read()
        except OSError:
            continue
        name = text[text.index("(") + 1:text.rindex(")")]
        name = "main (executor)" if tid == str(pid) else name
        fields = text.rsplit(")", 1)[1].split()
        ticks[name] = ticks.get(name, 0) + int(fields[11]) + int(fields[12])
    return ticks


def _run_queue_wait_ns(pid: int) -> int:
    """Time the process's main thread spent runnable but waiting for a CPU (schedstat), in ns."""
    try:
        with open(f"/proc/{pid}/task/{pid}/schedstat") as f:
            return int(f.read().split()[1])
    except (OSError, IndexError, ValueError):
        return 0


def _package_prefix() -> Path:
    env = {**os.environ, "AMENT_PREFIX_PATH": os.environ.get("AMENT_PREFIX_PATH", sys.prefix)}
    out = subprocess.run([sys.executable, "-c", LOOKUP], env=env, capture_output=True, text=True, check=True)
    return Path(out.stdout.strip()).parents[1]


def _node_executable() -> Path:
    return _package_prefix() / "lib" / "tire_start_ros" / "suspension_node"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", str(60 + os.getpid() % 40))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    return env


def _percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    if not s:
        return float("nan")
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


def _commands(kind: str, namespaces: list[str], work: Path, record: bool,
              params: tuple[str, ...]) -> list[tuple[list[str], dict[str, str]]]:
    """(command line, extra environment) of each process under test."""
    cmds = []
    if kind in PLAIN:
        for i, ns in enumerate(namespaces):
            args = [sys.executable, "-m", PLAIN[kind], "--ros-args"]
            if ns:
                args += ["-r", f"__ns:={ns}"]
            cmds.append((args, {"RELAY_COUNT_FILE": str(work / f"relay_count{i}")}))
        return cmds
    extra = ["-p", "max_input_gap:=5.0"]
    for p in params:
        extra += ["-p", p]
    if namespaces == [""]:
        args = [str(_node_executable()), "--ros-args", "--params-file", str(REPO / "msg_config/adverse.yaml"),
                *(["-p", f"record:={work / 'bag0'}"] if record else []), *extra]
        return [(args, {})]
    from tire_start_ros.node.vehicle import corner_nodes

    prefix = _package_prefix()
    corners = [ns.strip("/") for ns in namespaces]
    nodes = corner_nodes(REPO / "msg_config/vehicle.yaml", work / "bags" if record else "", False,
                         ",".join(corners))
    return [([*c.command(prefix), *extra], {}) for c in nodes]


def _bag_counts(bag: Path) -> dict[str, int]:
    from tire_start_ros.bags.reader import BagReader

    return {t: n for t, (_, n) in BagReader(bag).topics().items()}


def _realtime(args: list[str], priority: int | None) -> list[str]:
    """``args`` under SCHED_FIFO at ``priority`` (``chrt -f``; needs CAP_SYS_NICE), or as they are."""
    return ["chrt", "-f", str(priority), *args] if priority else args


def measure(kind: str, rate: float, duration: float, work: Path, namespaces: list[str] | None = None,
            stamps: str = "grid", record: bool = True, params: tuple[str, ...] = (),
            rt_node: int | None = None, rt_harness: int | None = None) -> dict[str, Any]:
    """One fresh graph of ``kind`` ("node" or "relay") in ``namespaces`` fed at ``rate`` per
    namespace for ``duration`` s; per-namespace drops and latencies, CPU per process.
    ``rt_node``/``rt_harness``: run the processes under test / the driver and the listener under
    SCHED_FIFO at that priority (the tail's lever, README *Speed*)."""
    namespaces = namespaces or [""]
    work.mkdir(parents=True, exist_ok=True)
    env = _env()
    with_x1 = kind == "node" and namespaces == [""]
    procs, logs = [], []
    for i, (args, extra) in enumerate(_commands(kind, namespaces, work, record, params)):
        log = open(work / f"{kind}{i}.log", "wb")  # noqa: SIM115 - closed below
        logs.append(log)
        procs.append(subprocess.Popen(_realtime(args, rt_node), env={**env, **extra},
                                      cwd=REPO if kind in PLAIN else work,
                                      stdout=log, stderr=subprocess.STDOUT))
    ready, stop = work / "ready", work / "stop"
    lout, dout = work / "listener.json", work / "driver.json"
    me = [sys.executable, "-m", "bench.bench_node"]
    ns_arg = ",".join(namespaces) if namespaces != [""] else "-"
    codes: list[Any] = []
    try:
        listener = subprocess.Popen(_realtime([*me, "listener", str(lout), str(ready), str(stop), ns_arg,
                                               "x1" if with_x1 else "-"], rt_harness), env=env, cwd=REPO)
        driver = subprocess.Popen(_realtime([*me, "driver", str(rate), str(duration), stamps, ns_arg,
                                             str(dout), str(ready)], rt_harness), env=env, cwd=REPO)
        while not ready.exists() and driver.poll() is None:
            time.sleep(0.01)
        time.sleep(0.5)  # the driver's first sample: ready + 0.5 s
        ticks0, threads0 = [_cpu_ticks(p.pid) for p in procs], _thread_ticks(procs[0].pid)
        wait0, t0 = _run_queue_wait_ns(procs[0].pid), time.monotonic()
        driver.wait(timeout=duration * 3 + 90)
        ticks1, threads1 = [_cpu_ticks(p.pid) for p in procs], _thread_ticks(procs[0].pid)
        wait1, t1 = _run_queue_wait_ns(procs[0].pid), time.monotonic()
        time.sleep(1.0)  # let the last outputs arrive
        stop.write_text("stop")
        listener.wait(timeout=60)
        if driver.returncode or listener.returncode:
            raise RuntimeError(f"driver/listener failed ({driver.returncode}, {listener.returncode})")
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                codes.append(p.wait(timeout=60))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
                codes.append("killed")
        for log in logs:
            log.close()
    d = json.loads(dout.read_text())
    lst = json.loads(lout.read_text())
    hz = os.sysconf("SC_CLK_TCK")
    span = max(t1 - t0, 1e-9)
    per_ns = []
    for i, ns in enumerate(namespaces):
        key = ns if ns else ""
        rec = lst[key]
        send_of = dict(zip(d["stamp_ns"], d["send_ns"][i], strict=True))
        stamps_rx = rec["wrench_stamp_ns"]
        lat = [(r - send_of[s]) / 1e6 for r, s in zip(rec["wrench_recv_ns"], stamps_rx, strict=True)
               if s in send_of]
        lat_x1 = [(r - send_of[s]) / 1e6 for r, s in zip(rec["x1_recv_ns"], stamps_rx, strict=False)
                  if s in send_of]
        if kind in PLAIN:
            count_file = work / f"relay_count{i}"
            received = int(count_file.read_text()) if count_file.exists() else len(rec["wrench_recv_ns"])
        elif record:
            bag = work / "bag0" if ns == "" else work / "bags" / ns.strip("/")
            received = _bag_counts(bag).get(f"{ns}/wheel/force", 0)
        else:
            received = len(rec["wrench_recv_ns"])
        per_ns.append({"ns": ns or "/", "sent": len(d["stamp_ns"]), "received": received,
                       "dropped": len(d["stamp_ns"]) - received, "at_listener": len(rec["wrench_recv_ns"]),
                       "latencies_ms": lat, "x1_latencies_ms": lat_x1,
                       "cpu": (ticks1[i] - ticks0[i]) / hz / span})
    threads = {name: (threads1.get(name, 0) - threads0.get(name, 0)) / hz / span for name in threads1}
    return {"kind": kind, "rate_hz": rate, "duration_s": duration, "stamps": stamps, "record": record,
            "achieved_rate_hz": len(d["stamp_ns"]) / d["elapsed_s"], "per_ns": per_ns, "exit_codes": codes,
            "runq_wait_ms_per_s": (wait1 - wait0) / 1e6 / span,
            "threads": {k: v for k, v in sorted(threads.items(), key=lambda kv: -kv[1]) if v > 0}}


def summary(run: dict[str, Any]) -> dict[str, Any]:
    """One run over all its namespaces: drops summed, latencies pooled, CPU per process (mean)."""
    lat = [x for p in run["per_ns"] for x in p["latencies_ms"]]
    lat_x1 = [x for p in run["per_ns"] for x in p["x1_latencies_ms"]]
    cpus = [p["cpu"] for p in run["per_ns"]]
    return {"kind": run["kind"], "rate_hz": run["rate_hz"], "n": len(run["per_ns"]),
            "sent": sum(p["sent"] for p in run["per_ns"]),
            "dropped": sum(p["dropped"] for p in run["per_ns"]),
            "at_listener": sum(p["at_listener"] for p in run["per_ns"]),
            "p50_ms": _percentile(lat, 50), "p99_ms": _percentile(lat, 99), "p999_ms": _percentile(lat, 99.9),
            "max_ms": max(lat, default=float("nan")),
            "x1_p50_ms": _percentile(lat_x1, 50), "x1_p99_ms": _percentile(lat_x1, 99),
            "cpu_mean": statistics.fmean(cpus), "cpu_max": max(cpus), "threads": run["threads"],
            "runq_wait_ms_per_s": run["runq_wait_ms_per_s"],
            "exit_codes": run["exit_codes"]}


def _row(s: dict[str, Any]) -> list[str]:
    return [s["kind"], f"{s['rate_hz']:.0f}", str(s["n"]), str(s["sent"]), str(s["dropped"]),
            f"{s['p50_ms']:.3f}", f"{s['p99_ms']:.3f}", f"{s['p999_ms']:.3f}", f"{s['max_ms']:.1f}",
            f"{100 * s['cpu_mean']:.1f} %"]


HEADER = ["process", "rate Hz (each)", "processes", "sent", "dropped", "p50 ms", "p99 ms", "p99.9 ms",
          "max ms", "CPU per process"]


def compare(rate: float, duration: float, rounds: int, work: Path, namespaces: list[str] | None = None,
            floors: list[dict] | None = None, **kw: Any) -> list[tuple[dict, dict]]:
    """(relay, node) summaries, round by round, rotating which starts; with ``floors`` (a list) the
    floor (bench/floor_node.py) runs in every round too, its summaries appended there."""
    pairs = []
    kinds = ("relay", "node", "floor") if floors is not None else ("relay", "node")
    for r in range(rounds):
        order = kinds[r % len(kinds):] + kinds[:r % len(kinds)]
        got = {k: summary(measure(k, rate, duration, work / f"{k}_{rate:.0f}_{r}", namespaces, **kw))
               for k in order}
        pairs.append((got["relay"], got["node"]))
        if floors is not None:
            floors.append(got["floor"])
        print(json.dumps({"round": r, "rate": rate, **{k: {x: v for x, v in s.items() if x != "threads"}
                                                        for k, s in got.items()},
                          "node_threads": got["node"]["threads"]}), file=sys.stderr)
    return pairs


def ceiling(summaries: list[dict], kind: str) -> float:
    """Highest rate of a sweep with 0 drops and p99 <= the goal (rates below it all pass too)."""
    best = 0.0
    for s in sorted((s for s in summaries if s["kind"] == kind), key=lambda s: s["rate_hz"]):
        if s["dropped"] == 0 and s["p99_ms"] <= GOAL_P99_MS:
            best = s["rate_hz"]
        else:
            break
    return best


def run(quick: bool = False) -> dict[str, Any]:
    corner_s, rounds = (5.0, 1) if quick else (30.0, 2)
    sweep_s = 2.0 if quick else 5.0
    main_s = 5.0 if quick else 60.0
    with tempfile.TemporaryDirectory(prefix="bench_node_") as tmp:
        work = Path(tmp)
        floors: list[dict] = []
        corners = compare(1000.0, corner_s, rounds, work / "corners", [f"/{c}" for c in CORNERS], floors)
        main = summary(measure("node", 1000.0, main_s, work / "main"))
        wall = summary(measure("node", 1000.0, min(5.0, main_s), work / "wall", stamps="wall"))
        sweep = []
        for rate in RATES[:3] if quick else RATES:
            for relay, node in compare(rate, sweep_s, 1, work / "sweep"):
                sweep += [relay, node]
    corner_rows = [_row(s) for (relay, node), floor in zip(corners, floors, strict=True)
                   for s in (relay, node, floor)]
    floor_ratios = [(f["cpu_mean"] / r["cpu_mean"], n["cpu_mean"] / f["cpu_mean"])
                    for (r, n), f in zip(corners, floors, strict=True)]
    ratios = [(n["cpu_mean"] / r["cpu_mean"], n["p50_ms"] / r["p50_ms"], n["p99_ms"] / r["p99_ms"])
              for r, n in corners]
    node_corner_ok = all(n["dropped"] == 0 and n["p50_ms"] <= r["p50_ms"] and n["p99_ms"] <= r["p99_ms"]
                         and n["cpu_mean"] <= 0.5 * r["cpu_mean"] for r, n in corners)
    node_best, relay_best = ceiling(sweep, "node"), ceiling(sweep, "relay")
    threads = corners[-1][1]["threads"]
    return {
        "title": "suspension_node: four corners and one node, side by side with a plain rclpy relay",
        "description": __doc__.split("\n\n", 2)[2].replace("\n", " "),
        "tables": [
            {"caption": f"four corners at 1 kHz each, {corner_s:.0f} s, recording on (node) — round by round",
             "header": HEADER, "rows": corner_rows},
            {"caption": "one process, rate sweep (relay and node alternately, fresh graph each)",
             "header": HEADER, "rows": [_row(s) for s in sweep]},
            {"caption": "one node, 1 kHz, adverse preset, record on: tire_wrench and x1 latency",
             "header": ["stamps", "s", "sent", "dropped", "p50 ms", "p99 ms", "p99.9 ms", "max ms",
                        "x1 p50 ms", "x1 p99 ms", "CPU"],
             "rows": [[st, f"{dur:.0f}", s["sent"], s["dropped"], f"{s['p50_ms']:.3f}", f"{s['p99_ms']:.3f}",
                       f"{s['p999_ms']:.3f}", f"{s['max_ms']:.1f}", f"{s['x1_p50_ms']:.3f}",
                       f"{s['x1_p99_ms']:.3f}", f"{100 * s['cpu_mean']:.1f} %"]
                      for st, dur, s in (("grid", main_s, main), ("wall", min(5.0, main_s), wall))]},
            {"caption": "where a corner node's CPU goes: per thread, last four-corner round (of a core)",
             "header": ["thread", "CPU"], "rows": [[k, f"{100 * v:.1f} %"] for k, v in threads.items()]},
        ],
        "checks": [
            {"goal": "four corners at 1 kHz: 0 drops, p50 and p99 ≤ the relay's, CPU ≤ half the relay's",
             "value": "; ".join(f"CPU {c:.2f}×, p50 {a:.2f}×, p99 {b:.2f}× the relay's"
                                for c, a, b in ratios),
             "passed": node_corner_ok},
            {"goal": "the floor of the node's outputs (bench/floor_node.py) against the relay: what no "
                     "code of the node can remove (informative)",
             "value": "; ".join(f"floor CPU {a:.2f}× the relay's, node {b:.2f}× the floor's"
                                for a, b in floor_ratios),
             "passed": None},
            {"goal": "one node's ceiling (0 drops, p99 ≤ 2 ms) ≥ 5 kHz",
             "value": f"node {node_best:.0f} Hz, relay {relay_best:.0f} Hz", "passed": node_best >= 5000},
            {"goal": f"one node, 1 kHz for {main_s:.0f} s: zero dropped, p99 ≤ 2 ms, CPU ≤ 50 %",
             "value": f"{main['dropped']} dropped, p99 {main['p99_ms']:.3f} ms, "
                      f"CPU {100 * main['cpu_mean']:.0f} %",
             "passed": (main["dropped"] == 0 and main["p99_ms"] <= GOAL_P99_MS
                        and main["cpu_mean"] <= GOAL_CPU)},
            {"goal": "1 kHz with wall-clock stamps (jittery dt): zero dropped, p99 ≤ 2 ms",
             "value": f"{wall['dropped']} dropped, p99 {wall['p99_ms']:.3f} ms",
             "passed": wall["dropped"] == 0 and wall["p99_ms"] <= GOAL_P99_MS},
        ],
        "notes": [
            "The machine is shared (2 cores); the driver and the listener run beside the tested processes. "
            "Compare node and relay within a round; absolute figures move with the load.",
            f"Exit codes after SIGINT: {corners[-1][1]['exit_codes']} (four corners), "
            f"{main['exit_codes']} (one node).",
        ],
    }


def tail(runs: int, seconds: float, work: Path, rt_node: int | None = None,
         rt_harness: int | None = None) -> list[dict]:
    """``runs`` consecutive 1 kHz runs of one node (fresh each), for the p99 / p99.9 table;
    optionally the node (and the driver and listener) under SCHED_FIFO."""
    out = []
    for i in range(runs):
        s = summary(measure("node", 1000.0, seconds, work / f"tail{i}", rt_node=rt_node,
                            rt_harness=rt_harness))
        out.append(s)
        print(json.dumps({k: v for k, v in s.items() if k != "threads"}), file=sys.stderr)
    return out


def _namespaces(arg: str) -> list[str]:
    return [""] if arg == "-" else arg.split(",")


if __name__ == "__main__":
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    if cmd == "driver":
        _driver(float(sys.argv[2]), float(sys.argv[3]), sys.argv[4], _namespaces(sys.argv[5]), sys.argv[6],
                sys.argv[7])
    elif cmd == "listener":
        _listener(sys.argv[2], sys.argv[3], sys.argv[4], _namespaces(sys.argv[5]), sys.argv[6] == "x1")
    elif cmd in ("corners", "ceiling", "tail"):
        with tempfile.TemporaryDirectory(prefix="bench_node_") as tmp:
            if cmd == "corners":
                secs = float(sys.argv[2]) if len(sys.argv) > 2 else 30.0
                rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 2
                floors: list[dict] = []
                res = compare(1000.0, secs, rounds, Path(tmp), [f"/{c}" for c in CORNERS], floors)
                print(json.dumps([[r, n, f] for (r, n), f in zip(res, floors, strict=True)], default=str))
            elif cmd == "ceiling":
                secs = float(sys.argv[2]) if len(sys.argv) > 2 else 5.0
                rates = [float(x) for x in sys.argv[3].split(",")] if len(sys.argv) > 3 else RATES
                rt = int(sys.argv[4]) if len(sys.argv) > 4 else None  # SCHED_FIFO, node and relay alike
                floors = []
                res = [s for rate in rates for pair in compare(rate, secs, 1, Path(tmp), None, floors,
                                                                rt_node=rt) for s in pair]
                print(json.dumps({"node": ceiling(res, "node"), "relay": ceiling(res, "relay"),
                                  "floor": ceiling(floors, "floor"), "runs": res + floors}, default=str))
            else:
                n = int(sys.argv[2]) if len(sys.argv) > 2 else 10
                secs = float(sys.argv[3]) if len(sys.argv) > 3 else 60.0
                rt_node = int(sys.argv[4]) if len(sys.argv) > 4 else None  # SCHED_FIFO priorities
                rt_harness = int(sys.argv[5]) if len(sys.argv) > 5 else None
                print(json.dumps(tail(n, secs, Path(tmp), rt_node, rt_harness), default=str))
    else:
        print(json.dumps(run(quick="--quick" in sys.argv), indent=1, default=str))
