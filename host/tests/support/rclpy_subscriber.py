"""A stock ROS 2 subscriber of the bridge's topics: rclpy on rmw_fastrtps_cpp
(the Jazzy default), from the wheels `cargo xtask setup` puts in
TARGET/venv-ros2. It subscribes to /mocas/wrench and /mocas/taxel_forces
with the QoS named on the command line, to /diagnostics and
/mocas/joint_states with rclpy's default (reliable) QoS, for DURATION
seconds, and prints what it received as one JSON object.

Usage: python rclpy_subscriber.py DURATION sensor|default

`sensor` is qos_profile_sensor_data with a history of 1000 (what
docs/integration.md tells a subscriber that must see every sample to use);
`default` is rclpy's default profile (reliable, keep last 10), which
matches only a reliable writer. ROS_DOMAIN_ID selects the domain.
"""

import json
import math
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, qos_profile_sensor_data

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray


def stamp_s(header):
    return header.stamp.sec + header.stamp.nanosec * 1e-9


class Stream:
    """What one topic delivered."""

    def __init__(self):
        self.count = 0
        self.frame_ids = set()
        self.stamps_back = 0
        self.last_stamp = None
        self.first_stamp = None
        # Receive time minus stamp, s: how old a sample was when it arrived.
        self.max_age_s = None
        self.min_age_s = None
        self.max_gap_s = 0.0
        self.first_at = None
        self.last_at = None

    def stamped(self, header):
        self.count += 1
        self.frame_ids.add(header.frame_id)
        t = stamp_s(header)
        if self.first_stamp is None:
            self.first_stamp = t
        if self.last_stamp is not None:
            if t < self.last_stamp:
                self.stamps_back += 1
            self.max_gap_s = max(self.max_gap_s, t - self.last_stamp)
        self.last_stamp = t
        now = time.monotonic()
        if self.first_at is None:
            self.first_at = now
        self.last_at = now
        age = time.time() - t
        self.max_age_s = age if self.max_age_s is None else max(self.max_age_s, age)
        self.min_age_s = age if self.min_age_s is None else min(self.min_age_s, age)

    def report(self, period_s=None):
        span = (self.last_stamp - self.first_stamp) if self.count else 0.0
        received_for = (self.last_at - self.first_at) if self.count else 0.0
        missing = None
        if period_s is not None and self.count:
            missing = max(0, round(span / period_s) + 1 - self.count)
        return {
            "count": self.count,
            "rate_hz": (self.count - 1) / received_for if received_for > 0 else 0.0,
            "missing": missing,
            "max_stamp_gap_ms": self.max_gap_s * 1000.0,
            "frame_ids": sorted(self.frame_ids),
            "stamps_back": self.stamps_back,
            "stamp_span_s": span,
            "max_age_s": self.max_age_s,
            "min_age_s": self.min_age_s,
        }


def main():
    duration = float(sys.argv[1])
    streams_qos = sys.argv[2]
    if streams_qos == "sensor":
        qos = QoSProfile(
            history=qos_profile_sensor_data.history,
            depth=1000,
            reliability=qos_profile_sensor_data.reliability,
            durability=qos_profile_sensor_data.durability,
        )
    elif streams_qos == "default":
        qos = QoSProfile(depth=10)
    else:
        raise SystemExit(f"QoS {streams_qos!r}: sensor or default")
    rclpy.init()
    node = rclpy.create_node("mocas_test_subscriber")
    wrench = Stream()
    wrench_max_planar = [0.0]
    forces_count = [0]
    forces_labels = set()
    forces_sizes = set()
    forces_max = [0.0]
    diag = {"count": 0, "names": set(), "levels": set(), "keys": set()}
    joints = Stream()
    joint_names = []
    joint_position = []

    def on_wrench(m):
        wrench.stamped(m.header)
        wrench_max_planar[0] = max(wrench_max_planar[0], math.hypot(m.wrench.force.x, m.wrench.force.y))

    def on_forces(m):
        forces_count[0] += 1
        for d in m.layout.dim:
            forces_labels.add(d.label)
            forces_sizes.add(d.size)
        if m.data:
            forces_max[0] = max(forces_max[0], max(m.data))

    def on_diag(m):
        diag["count"] += 1
        for s in m.status:
            diag["names"].add(s.name)
            diag["levels"].add(int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level))
            for kv in s.values:
                diag["keys"].add(kv.key)

    def on_joints(m):
        joints.stamped(m.header)
        joint_names[:] = list(m.name)
        joint_position[:] = list(m.position)

    node.create_subscription(WrenchStamped, "/mocas/wrench", on_wrench, qos)
    node.create_subscription(Float32MultiArray, "/mocas/taxel_forces", on_forces, qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, QoSProfile(depth=10))
    node.create_subscription(JointState, "/mocas/joint_states", on_joints, QoSProfile(depth=100))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + duration
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    # The types as the graph knows them (from the publisher's discovery data).
    types = {name: sorted(t) for name, t in node.get_topic_names_and_types() if name.startswith(("/mocas", "/diagnostics", "/tf"))}
    report = {
        "qos": streams_qos,
        # The board samples at 1 kHz: a stamp gap of more than 1 ms is
        # samples that did not arrive.
        "wrench": wrench.report(period_s=0.001),
        "wrench_max_planar_n": wrench_max_planar[0],
        "forces_count": forces_count[0],
        "forces_labels": sorted(forces_labels),
        "forces_sizes": sorted(forces_sizes),
        "forces_max": forces_max[0],
        "diagnostics_count": diag["count"],
        "diagnostics_names": sorted(diag["names"]),
        "diagnostics_levels": sorted(diag["levels"]),
        "diagnostics_keys": sorted(diag["keys"]),
        "joints": joints.report(),
        "joint_names": joint_names,
        "joint_position": joint_position,
        "types": types,
    }
    node.destroy_node()
    rclpy.shutdown()
    print(json.dumps(report))


if __name__ == "__main__":
    main()
