"""suspension_node under load: drops, input-to-x1 latency, CPU share, highest sustained rate.

    python -m bench.bench_node [--quick]     # this section only, printed as JSON
    python -m bench.run --only node          # as a section of bench/RESULTS.md

Three processes beside the node: the node itself (started through the `ros2 run` lookup,
get_package_prefix then lib/tire_start_ros/suspension_node, with the adverse preset, default QoS
and ``record`` on), a driver publishing wheel/force at a fixed rate, and a listener on
suspension/x1 and suspension/tire_wrench. Times are CLOCK_REALTIME in both processes.

- drops: samples sent minus samples the node received (its own bag's /wheel/force count, written
  by the node) and minus samples it published (the bag's /suspension/x1 count); the listener's
  own losses are reported apart.
- latency: the k-th x1 the listener receives is matched with the k-th tire_wrench (published right
  after it, carrying the sample stamp), hence with the send time of that stamp.
- CPU: utime + stime of the node's process (/proc/<pid>/stat) over the streaming window, as a
  share of one core.
- stamps: ``grid`` (t0 + n/rate, a sensor's own clock) or ``wall`` (time of publishing, jittery).
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
GOAL_P99_MS = 2.0
GOAL_CPU = 0.50
RATES = (1000.0, 1500.0, 2000.0, 5000.0, 10000.0)
LOOKUP = ("import os\nfrom ament_index_python.packages import get_package_prefix\n"
          "print(os.path.join(get_package_prefix('tire_start_ros'), 'lib', 'tire_start_ros'))\n")


# ----------------------------------------------------------------------------- child processes

def _driver(rate: float, duration: float, stamps: str, out: str, ready: str) -> None:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import qos_profile_sensor_data

    rclpy.init()
    node = rclpy.create_node(f"bench_driver_{os.getpid()}")
    pub = node.create_publisher(WrenchStamped, "wheel/force", qos_profile_sensor_data)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 or not os.path.exists(ready):
        if time.monotonic() > deadline:
            raise SystemExit("driver: the node or the listener did not come up")
        time.sleep(0.01)
    time.sleep(0.5)  # let discovery settle both ways
    n_total = int(rate * duration)
    period = 1.0 / rate
    period_ns = int(round(1e9 / rate))
    t0_ns = time.time_ns()
    start = time.perf_counter()
    send = [0] * n_total
    stamp_of = [0] * n_total
    msg = WrenchStamped()
    n = 0
    while n < n_total:
        due = start + n * period
        wait = due - time.perf_counter()
        if wait > 0:
            time.sleep(wait)  # no busy-wait: the driver must not take a core from the node
        now = time.time_ns()
        s = t0_ns + n * period_ns if stamps == "grid" else now
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(s, 1_000_000_000)
        msg.wrench.force.z = 1000.0 if (n // 500) % 2 else -1000.0  # a square wave
        pub.publish(msg)
        send[n] = now
        stamp_of[n] = s
        n += 1
    elapsed = time.perf_counter() - start
    Path(out).write_text(json.dumps({"send_ns": send, "stamp_ns": stamp_of, "elapsed_s": elapsed}))
    node.destroy_node()
    rclpy.try_shutdown()


def _listener(out: str, ready: str, stop: str) -> None:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    rclpy.init()
    node = rclpy.create_node(f"bench_listener_{os.getpid()}")
    qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    x1_recv: list[int] = []
    wrench_stamp: list[int] = []
    sub_x1 = node.create_subscription(Float64, "suspension/x1", lambda m: x1_recv.append(time.time_ns()), qos)
    node.create_subscription(
        WrenchStamped, "suspension/tire_wrench",
        lambda m: wrench_stamp.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec), qos)
    deadline = time.monotonic() + 30
    while sub_x1.get_publisher_count() == 0:
        if time.monotonic() > deadline:
            raise SystemExit("listener: no suspension/x1 publisher")
        rclpy.spin_once(node, timeout_sec=0.05)
    Path(ready).write_text("ready")
    from tire_start_ros.node.suspension_node import make_executor

    executor = make_executor("events")  # the cheapest receive path: the listener shares the CPU
    executor.add_node(node)
    while not os.path.exists(stop):
        executor.spin_once(timeout_sec=0.05)
    Path(out).write_text(json.dumps({"x1_recv_ns": x1_recv, "wrench_stamp_ns": wrench_stamp}))
    node.destroy_node()
    rclpy.try_shutdown()


# ----------------------------------------------------------------------------- orchestration

def _cpu_ticks(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime, stime (fields 14, 15)


def _node_executable() -> Path:
    env = {**os.environ, "AMENT_PREFIX_PATH": sys.prefix}
    out = subprocess.run([sys.executable, "-c", LOOKUP], env=env, capture_output=True, text=True, check=True)
    return Path(out.stdout.strip()) / "suspension_node"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", str(60 + os.getpid() % 40))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def _percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    if not s:
        return float("nan")
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


def measure(runs: list[tuple[float, float, str]], work: Path, params: tuple[str, ...] = (),
            record: bool = True) -> list[dict]:
    """One node (record on) for a series of (rate Hz, duration s, stamps) runs, one after another.

    Without ``record`` the node's received count is taken from the listener (an upper bound on
    drops, which then include the listener's own losses)."""
    env = _env()
    bag = work / "bag"
    log = open(work / "node.log", "wb")  # noqa: SIM115 - closed below
    args = [str(_node_executable()), "--ros-args", "--params-file", str(REPO / "msg_config/adverse.yaml"),
            "-p", "max_input_gap:=5.0", *(["-p", f"record:={bag}"] if record else [])]
    for p in params:
        args += ["-p", p]
    node = subprocess.Popen(args, env=env, cwd=work, stdout=log, stderr=subprocess.STDOUT)
    results = []
    try:
        for i, (rate, duration, stamps) in enumerate(runs):
            ready, stop = work / f"ready{i}", work / f"stop{i}"
            lout, dout = work / f"listener{i}.json", work / f"driver{i}.json"
            me = [sys.executable, "-m", "bench.bench_node"]
            listener = subprocess.Popen([*me, "listener", str(lout), str(ready), str(stop)],
                                        env=env, cwd=REPO)
            driver = subprocess.Popen([*me, "driver", str(rate), str(duration), stamps, str(dout),
                                       str(ready)], env=env, cwd=REPO)
            # CPU window: from the driver's first sample (ready + 0.5 s) to its last
            while not ready.exists() and driver.poll() is None:
                time.sleep(0.01)
            time.sleep(0.5)
            ticks0, t0 = _cpu_ticks(node.pid), time.monotonic()
            driver.wait(timeout=duration * 3 + 60)
            ticks1, t1 = _cpu_ticks(node.pid), time.monotonic()
            time.sleep(1.0)  # let the last outputs arrive
            stop.write_text("stop")
            listener.wait(timeout=60)
            if driver.returncode or listener.returncode:
                raise RuntimeError(f"driver/listener failed ({driver.returncode}, {listener.returncode})")
            d = json.loads(dout.read_text())
            lst = json.loads(lout.read_text())
            send_of = dict(zip(d["stamp_ns"], d["send_ns"], strict=True))
            lat = [(recv - send_of[s]) / 1e6 for recv, s in zip(lst["x1_recv_ns"], lst["wrench_stamp_ns"],
                                                                 strict=False) if s in send_of]
            cpu = (ticks1 - ticks0) / os.sysconf("SC_CLK_TCK") / max(t1 - t0, 1e-9)
            results.append({"rate_hz": rate, "duration_s": duration, "stamps": stamps,
                            "sent": len(d["send_ns"]), "achieved_rate_hz": len(d["send_ns"]) / d["elapsed_s"],
                            "listener_x1": len(lst["x1_recv_ns"]), "latencies_ms": lat, "cpu": cpu,
                            "listener_wrench": len(lst["wrench_stamp_ns"])})
    finally:
        if node.poll() is None:
            node.send_signal(signal.SIGINT)
        try:
            code = node.wait(timeout=60)
        except subprocess.TimeoutExpired:
            node.kill()
            node.wait()
            code = "killed: no exit within 60 s of SIGINT"
        log.close()
    if not record:
        for r in results:
            r["node_received"] = r["listener_wrench"]
            r["dropped"] = r["sent"] - r["node_received"]
            r["node_exit_code"] = code
        return results
    from tire_start_ros.bags.reader import BagReader

    topics = BagReader(bag).topics()
    # split the node's own counts per run by the stamps of the received /wheel/force messages
    received = [0] * len(runs)
    published = topics.get("/suspension/x1", ("", 0))[1]
    reader = BagReader(bag)
    sent_stamps = [set(json.loads((work / f"driver{r_i}.json").read_text())["stamp_ns"])
                   for r_i in range(len(results))]
    for m in reader.messages(["/wheel/force"]):
        s = m.message.header.stamp.sec * 1_000_000_000 + m.message.header.stamp.nanosec
        for r_i, stamps in enumerate(sent_stamps):
            if s in stamps:
                received[r_i] += 1
                break
    for r_i, r in enumerate(results):
        r["node_received"] = received[r_i]
        r["dropped"] = r["sent"] - received[r_i]
        r["node_exit_code"] = code
    results[-1]["bag_x1_total"] = published
    results[-1]["bag_force_total"] = topics.get("/wheel/force", ("", 0))[1]
    return results


def _summary(r: dict) -> dict:
    lat = r["latencies_ms"]
    return {**{k: v for k, v in r.items() if k != "latencies_ms"},
            "p50_ms": _percentile(lat, 50), "p99_ms": _percentile(lat, 99),
            "max_ms": max(lat, default=float("nan")),
            "mean_ms": statistics.fmean(lat) if lat else float("nan")}


def run(quick: bool = False) -> dict[str, Any]:
    main_s = 5.0 if quick else 60.0
    step_s = 2.0 if quick else 5.0
    with tempfile.TemporaryDirectory(prefix="bench_node_") as tmp:
        work = Path(tmp)
        (work / "main").mkdir()
        main = [_summary(r) for r in measure([(1000.0, main_s, "grid"), (1000.0, min(5.0, main_s), "wall")],
                                             work / "main")]
        (work / "norecord").mkdir()
        norec = [_summary(r) for r in measure([(1000.0, 10.0 if not quick else 3.0, "grid")],
                                              work / "norecord", record=False)]
        for r in norec:
            r["stamps"] += ", record off"
        (work / "sweep").mkdir()
        sweep = [_summary(r) for r in measure([(rate, step_s, "grid") for rate in RATES], work / "sweep")]
    # sustained: nothing dropped and the node keeps up (median latency within the p99 goal)
    best = max((s["rate_hz"] for s in sweep if s["dropped"] == 0 and s["p50_ms"] <= GOAL_P99_MS),
               default=0.0)
    m = main[0]
    rows = [[f"{r['rate_hz']:.0f}", r["stamps"], f"{r['duration_s']:.0f}", r["sent"], r["node_received"],
             r["dropped"], r["listener_x1"], f"{r['p50_ms']:.3f}", f"{r['p99_ms']:.3f}", f"{r['max_ms']:.1f}",
             f"{100 * r['cpu']:.0f} %"] for r in main + norec + sweep]
    header = ["rate Hz", "stamps", "s", "sent", "node got", "dropped", "x1 at listener", "p50 ms", "p99 ms",
              "max ms", "node CPU"]
    return {
        "title": "suspension_node: 1 kHz with recording, latency, CPU, highest rate",
        "description": (
            "The node runs in its own process (through the `ros2 run` lookup, adverse preset, default QoS: "
            "sensor-data inputs, reliable depth-10 outputs, `record` on); a driver process publishes "
            "wheel/force, a listener process receives suspension/x1 and suspension/tire_wrench. "
            "`grid` stamps are t0 + n/rate (a sensor clock); `wall` stamps are the publishing time, "
            "so every dt differs. Without recording, drops are counted at the listener. "
            "Drops = sent − received by the node (its own bag). Latency = x1 receive "
            "time − send time. CPU = utime+stime of the node process over the stream / wall time. The sweep "
            f"steps the rate with {step_s:.0f} s runs on one node."),
        "tables": [{"caption": "runs (first two: the main 1 kHz runs; third: the same without recording; "
                    "then the rate sweep)", "header": header,
                    "rows": rows}],
        "checks": [
            {"goal": f"1 kHz for {main_s:.0f} s, grid stamps: zero dropped samples",
             "value": f"{m['dropped']} dropped of {m['sent']}", "passed": m["dropped"] == 0},
            {"goal": f"input→x1 latency p99 ≤ {GOAL_P99_MS} ms", "value": f"p50 {m['p50_ms']:.3f} ms, "
             f"p99 {m['p99_ms']:.3f} ms", "passed": m["p99_ms"] <= GOAL_P99_MS},
            {"goal": f"node CPU ≤ {100 * GOAL_CPU:.0f} % of one core", "value": f"{100 * m['cpu']:.0f} %",
             "passed": m["cpu"] <= GOAL_CPU},
            {"goal": "1 kHz with wall-clock stamps (jittery dt): zero dropped, p99 ≤ 2 ms",
             "value": f"{main[1]['dropped']} dropped of {main[1]['sent']}, p99 {main[1]['p99_ms']:.1f} ms, "
             f"CPU {100 * main[1]['cpu']:.0f} %",
             "passed": main[1]["dropped"] == 0 and main[1]["p99_ms"] <= GOAL_P99_MS},
            {"goal": "highest sustained rate: no drops and p50 latency ≤ 2 ms (grid stamps, record on)",
             "value": f"{best:.0f} Hz", "passed": None},
            {"goal": "for comparison, 1 kHz with record off: p99 ≤ 2 ms, CPU ≤ 50 %",
             "value": f"p50 {norec[0]['p50_ms']:.3f} ms, p99 {norec[0]['p99_ms']:.3f} ms, "
             f"CPU {100 * norec[0]['cpu']:.0f} %, {norec[0]['dropped']} dropped",
             "passed": norec[0]["p99_ms"] <= GOAL_P99_MS and norec[0]["cpu"] <= GOAL_CPU},
        ],
        "notes": [
            "With wall-clock stamps every sample has a new dt, and the stepper's (Phi, Gamma) cache is keyed "
            "by the exact dt, so each sample pays a matrix exponential: ≈70 µs per sample in process with "
            "one BLAS thread, ≈0.75 ms with OpenBLAS's thread pool, which is why the node sets "
            "OPENBLAS_NUM_THREADS=1 (grid stamps: ≈13 µs vs ≈27 µs per model step).",
            "The machine is shared (2 cores; other test runs were active, see the load average), and the "
            "driver and the listener run beside the node on the same 2 cores: latency tails are sensitive "
            "to that.",
            f"Node exit code after SIGINT: {m['node_exit_code']}; bag /wheel/force total "
            f"{main[-1].get('bag_force_total')}, /suspension/x1 total {main[-1].get('bag_x1_total')}.",
        ],
    }


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "driver":
        _driver(float(sys.argv[2]), float(sys.argv[3]), sys.argv[4], sys.argv[5], sys.argv[6])
    elif len(sys.argv) > 1 and sys.argv[1] == "listener":
        _listener(sys.argv[2], sys.argv[3], sys.argv[4])
    else:
        print(json.dumps(run(quick="--quick" in sys.argv), indent=1, default=str))
