"""``tire-start play``: publish a bag's messages at their recorded offsets, with /clock."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

from tire_start_ros.cli.common import RosSession, UserError, print_json, require_ros


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "play", help="publish a bag's messages on their topics, with /clock",
        description="Publish every message of a bag (raw CDR, so stamps are unchanged) at its "
        "recorded log-time offset, scaled by --rate. With --clock, /clock (rosgraph_msgs/Clock) "
        "carries the bag's time at --clock-rate Hz and at each message, so nodes with "
        "use_sim_time follow the bag. A progress line on stderr shows the bag time and the "
        "rate achieved.")
    p.add_argument("bag", help="a rosbag2 directory or an .mcap file")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    p.add_argument("--clock", action="store_true", help="publish /clock")
    p.add_argument("--clock-rate", type=float, default=100.0, help="/clock rate in Hz (default 100)")
    p.add_argument("--loop", action="store_true", help="play again from the start until Ctrl-C")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    p.add_argument("--namespace", default=None, help="the bag's topics live under this namespace")
    p.add_argument("--delay", type=float, default=0.0,
                   help="wait S seconds after creating the publishers (discovery), default 0")
    p.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                   help="before playing, wait up to S seconds until every topic (and /clock) has "
                   "a subscriber, e.g. a recorder that is still discovering the publishers")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--json", action="store_true", help="print a JSON summary on exit")
    p.set_defaults(func=run)


def _positive(name: str, v: float) -> None:
    if not (v > 0 and math.isfinite(v)):
        raise UserError(f"--{name} must be a positive number, got {v}")


def run(args: argparse.Namespace) -> int:
    require_ros()  # before reading the bag: a plain install says at once what it lacks
    _positive("rate", args.rate)
    _positive("clock-rate", args.clock_rate)
    if not (args.delay >= 0 and math.isfinite(args.delay)):
        raise UserError(f"--delay must be a non-negative number, got {args.delay}")
    if not (args.wait_for_subscribers >= 0 and math.isfinite(args.wait_for_subscribers)):
        raise UserError(f"--wait-for-subscribers must be a non-negative number of seconds, got "
                        f"{args.wait_for_subscribers}")
    from tire_start_ros.bags.reader import BagError
    from tire_start_ros.cli.bag_open import open_bag, print_warnings

    reader = open_bag(args.bag, "play")
    seen = len(reader.warnings)
    if args.topics:
        selected = []
        for t in args.topics:
            name = reader.resolve(t, args.namespace)
            if name is None:
                raise UserError(f"{args.bag}: no topic {t!r} (the bag has {', '.join(reader.topics())})")
            selected.append(name)
    else:
        selected = list(reader.topics())
    if not selected or not any(reader.topics()[t][1] for t in selected):
        raise UserError(f"{args.bag}: no messages to play")

    import rclpy

    from tire_start_ros.bags.schemas import SchemaError
    from tire_start_ros.node.messages import message_class
    from tire_start_ros.node.qos import recorded_qos

    session = RosSession()
    context, stop = session.context, session.stop
    published = 0
    loops = 0
    wall = 0.0
    span_s = 0.0
    try:
        node = rclpy.create_node(f"tire_start_player_{os.getpid()}", context=context)
        pubs = {}
        for topic in selected:
            ty = reader.topics()[topic][0]
            try:
                cls = message_class(ty)
            except SchemaError:
                print(f"tire-start play: warning: {topic}: {ty} is not installed; not played",
                      file=sys.stderr)
                continue
            profiles = reader.offered_qos(topic)
            qos = recorded_qos(profiles[0] if profiles else None, 10000)
            pubs[topic] = node.create_publisher(cls, topic, qos)
        clock_pub = None
        if args.clock:
            from rosgraph_msgs.msg import Clock

            clock_pub = node.create_publisher(Clock, "/clock", 10)
            clock_msg = Clock()
        if args.wait_for_subscribers > 0:
            everyone = [*pubs.values(), *([clock_pub] if clock_pub is not None else [])]
            t_give_up = time.monotonic() + args.wait_for_subscribers
            while not stop["flag"] and time.monotonic() < t_give_up and any(
                    p.get_subscription_count() == 0 for p in everyone):
                time.sleep(0.02)
            alone = [p.topic_name for p in everyone if p.get_subscription_count() == 0]
            if alone:
                print(f"tire-start play: warning: no subscriber yet on {', '.join(alone)}; playing anyway",
                      file=sys.stderr)
            else:
                time.sleep(0.2)  # let the matched subscribers finish their side of the handshake
        elif not args.delay and not any(p.get_subscription_count() for p in pubs.values()):
            # found from outside: a live node missed the first 30 % of a bag played like this
            print("tire-start play: note: no subscriber has matched yet and playing starts at once: a node "
                  "still discovering the publishers misses the first messages (--wait-for-subscribers S "
                  "waits for them)", file=sys.stderr)
        if args.delay:
            time.sleep(args.delay)

        def publish_clock(t_ns: int) -> None:
            clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
            clock_pub.publish(clock_msg)

        clock_period = 1.0 / args.clock_rate
        t_wall0 = time.monotonic()
        while not stop["flag"]:
            t_start = time.monotonic()
            bag_t0 = None
            last_progress = 0.0
            next_clock = t_start
            try:
                for topic, _ty, log, data in reader.raw_messages(list(pubs)):
                    if bag_t0 is None:
                        bag_t0 = log
                    target = t_start + (log - bag_t0) / 1e9 / args.rate
                    while True:
                        now = time.monotonic()
                        if stop["flag"] or now >= target:
                            break
                        if clock_pub is not None and next_clock <= now:
                            publish_clock(bag_t0 + int((now - t_start) * args.rate * 1e9))
                            next_clock += clock_period
                        wake = min(target, next_clock) if clock_pub is not None else target
                        time.sleep(max(0.0, min(wake - now, 0.05)))
                    if stop["flag"]:
                        break
                    if clock_pub is not None:
                        publish_clock(log)
                    pubs[topic].publish(data)
                    published += 1
                    span_s = (log - bag_t0) / 1e9
                    now = time.monotonic()
                    if not args.quiet and now - last_progress > 0.5:
                        last_progress = now
                        achieved = span_s / (now - t_start) if now > t_start else 0.0
                        print(f"\r[play] bag time {span_s:9.3f} s  rate {achieved:6.2f}x  "
                              f"messages {published}", end="", file=sys.stderr, flush=True)
            except BagError as exc:
                raise UserError(str(exc)) from None
            if not args.quiet and len(reader.warnings) > seen:
                print(file=sys.stderr)  # end the progress line
            seen = print_warnings(reader, "play", seen)
            loops += 1
            if not args.loop:
                break
        wall = time.monotonic() - t_wall0
        from rclpy.duration import Duration

        for pub in [*pubs.values(), *([clock_pub] if clock_pub is not None else [])]:
            pub.wait_for_all_acked(Duration(seconds=2))  # reliable messages reach the subscribers
    finally:
        session.close()
    if not args.quiet:
        print(f"\r[play] done: {published} messages, {span_s:.3f} s of bag time in {wall:.3f} s"
              + (" (stopped)" if stop["flag"] else ""), file=sys.stderr)
    if args.json:
        print_json({"bag": str(args.bag), "published": published, "loops": loops,
                    "bag_seconds": span_s, "wall_seconds": wall, "stopped": stop["flag"]})
    return 0
