"""A client of the planner that subscribed to ~/events and then stopped taking anything:
run as ``python stuck_client.py <events topic>``; it prints ``matched`` once the planner's
writer is matched, then never spins again until it is killed.

Its keep-all reader takes answers until it is full (Fast DDS's default: 5000 samples),
then acknowledges no more: what a hung or stopped subscriber does to the planner.
"""
from __future__ import annotations

import signal
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

MATCH_TIMEOUT = 60.0


def main() -> int:
    rclpy.init()
    node = Node('stuck_client')
    topic = sys.argv[1]
    node.create_subscription(String, topic, lambda msg: None, QoSProfile(
        history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE))
    deadline = time.monotonic() + MATCH_TIMEOUT
    while node.count_publishers(topic) == 0:
        if time.monotonic() > deadline:
            return 1
        rclpy.spin_once(node, timeout_sec=0.1)
    print('matched', flush=True)
    signal.pause()
    return 0


if __name__ == '__main__':
    sys.exit(main())
