"""Test helper process: publishes sensor_msgs/JointState at a fixed rate and counts.

    python joint_state_pub.py [--topic /joint_states] [--rate 1000] [--count 3000]
                              [--joints 5] [--wait-subscribers 1] [--hold]
                              [--go-file PATH]

Waits (at most --wait-timeout s) until --wait-subscribers subscriptions are
matched and prints 'MATCHED'. The writer cannot see the readers' side of
the match, and a volatile reader misses what is published before it: with
--go-file it then waits (as long again at most) until PATH exists, which
the test creates once the reader has said it matched. Then it publishes --count messages paced by the wall
clock at --rate Hz (absolute deadlines, so a late message does not shift the
rest), message k stamped k / rate s with positions k * 1e-3 rad, waits until
every matched reader acknowledged them all, and prints 'PUBLISHED <count>
<wall s>' (the publishing time). With --hold it keeps running (publishing
nothing) until SIGINT, so late subscribers still see the publisher; else it
exits. Also publishes std_msgs/String on /robot_description (transient-local)
with --urdf FILE.
"""

import argparse
import sys
import time
from pathlib import Path

import _common  # noqa: F401  (sys.path)
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--topic', default='/joint_states')
    ap.add_argument('--rate', type=float, default=1000.0)
    ap.add_argument('--count', type=int, default=3000)
    ap.add_argument('--joints', type=int, default=5)
    ap.add_argument('--wait-subscribers', type=int, default=1)
    ap.add_argument('--wait-timeout', type=float, default=30.0)
    ap.add_argument('--hold', action='store_true')
    ap.add_argument('--urdf', default='')
    ap.add_argument('--go-file', default='')
    args = ap.parse_args()
    rclpy.init()
    node = Node('tspfl_test_joint_state_pub')
    # the whole run stays in the writer's history: a reader that matched
    # a moment late still gets every message by reliable repair
    reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                          depth=max(10, args.count),
                          reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(JointState, args.topic, reliable)
    if args.urdf:
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        desc = node.create_publisher(String, '/robot_description', latched)
        with open(args.urdf) as f:
            desc.publish(String(data=f.read()))
    try:
        deadline = time.monotonic() + args.wait_timeout
        while pub.get_subscription_count() < args.wait_subscribers:
            if time.monotonic() > deadline:
                print(f'TIMEOUT waiting for {args.wait_subscribers} subscribers', flush=True)
                return 3
            time.sleep(0.01)
        print('MATCHED', flush=True)
        if args.go_file:
            go = Path(args.go_file)
            deadline = time.monotonic() + args.wait_timeout
            while not go.exists():
                if time.monotonic() > deadline:
                    print(f'TIMEOUT waiting for {go}', flush=True)
                    return 3
                time.sleep(0.01)
        msg = JointState()
        msg.name = [f'joint{i + 1}' for i in range(args.joints)]
        period = 1.0 / args.rate
        period_ns = round(1e9 / args.rate)
        t0 = time.monotonic()
        for k in range(args.count):
            wait = t0 + k * period - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            ns = k * period_ns
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            msg.position = [k * 1e-3] * args.joints
            msg.velocity = [1.0] * args.joints
            msg.effort = [0.5 * (i % 2) for i in range(args.joints)]
            pub.publish(msg)
        wall = time.monotonic() - t0
        # delivered: every matched reader acknowledged every message
        if not pub.wait_for_all_acked(Duration(seconds=args.wait_timeout)):
            print(f'TIMEOUT waiting for the readers to acknowledge', flush=True)
            return 3
        print(f'PUBLISHED {args.count} {wall:.3f}', flush=True)
        if args.hold:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
