"""``tire-start record``: record live topics to a rosbag2 MCAP bag (contract §3)."""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time

from tire_start_ros.cli.common import RosSession, UserError, print_json, require_ros


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "record", help="record live topics to a rosbag2 MCAP bag",
        description="Record topics to BAG/ (metadata.yaml + BAG_0.mcap). Each topic's type is "
        "discovered from the ROS graph; a topic is subscribed as soon as a publisher appears, "
        "with a QoS compatible with every publisher. Stops on Ctrl-C, SIGTERM or --duration, "
        "and closes the bag cleanly; chunks are closed every second, so even a killed recorder "
        "leaves a readable bag.")
    p.add_argument("bag", help="bag directory to create")
    p.add_argument("topics", nargs="+", metavar="TOPIC", help="topics to record (relative names "
                   "are resolved in --namespace, default the root namespace)")
    p.add_argument("--namespace", default="", metavar="NS",
                   help="resolve relative topic names in NS, e.g. /front_left: `record BAG "
                   "--namespace /front_left suspension/x1 /ambient/temperature` records one corner")
    p.add_argument("--compression", choices=("zstd", "none"), default="zstd",
                   help="MCAP chunk compression (default zstd)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.add_argument("--chunk-interval", type=float, default=1.0,
                   help="close a chunk at least every S seconds (default 1)")
    p.add_argument("--json", action="store_true", help="print the counts as JSON on exit")
    p.set_defaults(func=run)


# ROS 2 topic names (design article "Topic and Service name mapping"): tokens of [A-Za-z0-9_], not
# starting with a digit, separated by single slashes, optionally absolute.
_TOPIC = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


def _qos_for(publishers: list) -> object:
    """A subscription QoS every publisher can serve (best effort if any offers only that)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    profiles = [p.qos_profile for p in publishers]
    best_effort = any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in profiles)
    latched = bool(profiles) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=10000,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _source_time(info: object) -> int | None:
    """The publisher's source timestamp from rclpy's MessageInfo, as the publish time."""
    try:
        t = int(info["source_timestamp"])  # type: ignore[index]
    except (TypeError, KeyError, ValueError):
        return None
    return t if t > 0 else None


def _drain(sub: object, topic: str, writer: object, limit: int = 20000) -> None:
    """Take every queued message of a subscription without a wait-set round per message.

    The executor's spin_once costs far more than a take; draining keeps up with 10 kHz and more.
    """
    handle = sub.handle  # type: ignore[attr-defined]
    take = handle.take_message
    msg_type = sub.msg_type  # type: ignore[attr-defined]
    write = writer.write  # type: ignore[attr-defined]
    with handle:
        for _ in range(limit):
            got = take(msg_type, True)
            if got is None:
                return
            write(topic, got[0], time.time_ns(), _source_time(got[1]))


def run(args: argparse.Namespace) -> int:
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise UserError(f"--duration must be a positive number of seconds, got {args.duration}")
    if os.path.exists(args.bag):
        raise UserError(f"{args.bag} already exists; choose a new bag path")
    require_ros()  # a plain install (no [ros] extra): one line naming what to install
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from tire_start_ros.bags.schemas import SchemaError
    from tire_start_ros.bags.writer import BagWriteError, BagWriter
    from tire_start_ros.node.messages import message_class

    bad = [t for t in args.topics if not _TOPIC.fullmatch(t)]
    if bad:
        raise UserError(f"not a ROS topic name: {', '.join(map(repr, bad))} (names are tokens of letters, "
                        "digits and _, not starting with a digit, separated by /)")
    from tire_start_ros.bags.topics import resolve

    wanted = list(dict.fromkeys(resolve(args.namespace, t) for t in args.topics))
    session = RosSession()
    context, stop = session.context, session.stop
    writer = None
    error: str | None = None
    try:
        node = rclpy.create_node(f"tire_start_recorder_{os.getpid()}", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        writer = BagWriter(args.bag, compression=args.compression, chunk_interval_s=args.chunk_interval)
        # Ready: signals are handled from here on (a script may wait for this line before stopping us).
        print(f"tire-start record: recording to {args.bag}: {', '.join(wanted)} (Ctrl-C or SIGTERM stops)",
              file=sys.stderr, flush=True)
        subs: dict[str, object] = {}
        classes: dict[str, type] = {}
        pending = list(wanted)
        t_end = None if args.duration is None else time.monotonic() + args.duration
        last_look = last_qos_look = 0.0

        def subscribe(topic: str, pubs: list) -> None:
            def callback(data: bytes, info: object, _topic: str = topic) -> None:
                writer.write(_topic, data, time.time_ns(), _source_time(info))

            subs[topic] = node.create_subscription(classes[topic], topic, callback, _qos_for(pubs), raw=True)

        while not stop["flag"] and (t_end is None or time.monotonic() < t_end):
            if pending and time.monotonic() - last_look > 0.1:
                last_look = time.monotonic()
                graph = dict(node.get_topic_names_and_types())
                for topic in list(pending):
                    types = graph.get(topic)
                    # a topic only subscribed to (a node waiting for its input) has no QoS to match
                    # yet: found from outside, a reliable subscription then missed a best-effort
                    # publisher that came later
                    pubs = node.get_publishers_info_by_topic(topic) if types else []
                    if not pubs:
                        continue
                    try:
                        classes[topic] = message_class(types[0])
                    except SchemaError as exc:
                        print(f"tire-start record: warning: {topic}: {exc}; not recorded", file=sys.stderr)
                        pending.remove(topic)
                        continue
                    writer.add_topic(topic, types[0], [p.qos_profile for p in pubs])
                    subscribe(topic, pubs)
                    pending.remove(topic)
                    print(f"tire-start record: recording {topic} ({types[0]})", file=sys.stderr)
            if time.monotonic() - last_qos_look > 1.0:  # a best-effort publisher joined a reliable one
                last_qos_look = time.monotonic()
                for topic, sub in list(subs.items()):
                    pubs = node.get_publishers_info_by_topic(topic)
                    if (sub.qos_profile.reliability != _qos_for(pubs).reliability  # type: ignore[attr-defined]
                            and _qos_for(pubs).reliability.name == "BEST_EFFORT"):
                        _drain(sub, topic, writer)
                        node.destroy_subscription(sub)
                        subscribe(topic, pubs)
                        print(f"tire-start record: {topic}: a best-effort publisher appeared; subscribed "
                              "best effort from now on", file=sys.stderr)
            executor.spin_once(timeout_sec=0.05)
            for topic, sub in subs.items():
                _drain(sub, topic, writer)
    except BagWriteError as exc:
        error = str(exc)
    finally:
        try:
            if writer is not None:
                writer.close()
        except BagWriteError as exc:
            error = error or str(exc)
        session.close()
    if error:
        raise UserError(error)
    counts = writer.counts if writer is not None else {}
    missing = [t for t in wanted if t not in counts]
    if args.json:
        print_json({"bag": args.bag, "counts": counts, "never_seen": missing})
    else:
        for t in wanted:
            print(f"{t}: {counts.get(t, 0)} messages" + ("" if t in counts else " (never published)"))
    return 0
