"""A SUMMIT-XL base as a stock ROS 2 node: rclpy on rmw_fastrtps_cpp (the
Jazzy default), from the wheels `cargo xtask setup` puts in
TARGET/venv-ros2. It does what host/tests/support/base_double.rs does, so
the drive tests run against either: it takes the twist on the driver's
topic, integrates it as a kinematic base, publishes nav_msgs/Odometry at
50 Hz (for the first ODOMETRY_FOR seconds only), optionally calls the
drive's std_srvs/SetBool enable service, and at the end writes every twist
it received as JSON lines to OUT (and the enable call's outcome to
OUT.enable).

Usage: python rclpy_base.py TWIST_TOPIC ODOM_TOPIC ENABLE_SERVICE
       plain|stamped DURATION ODOMETRY_FOR OUT ENABLE_AT

ENABLE_AT < 0: no call. ROS_DOMAIN_ID selects the domain. The twist and
odometry use ROS 2's default QoS (reliable, keep last 10), as Robotnik's
driver does.
"""

import json
import math
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from std_srvs.srv import SetBool


def main():
    twist_topic, odom_topic, enable_service, kind = sys.argv[1:5]
    duration, odometry_for = float(sys.argv[5]), float(sys.argv[6])
    out = sys.argv[7]
    enable_at = float(sys.argv[8])
    stamped = kind == "stamped"

    rclpy.init()
    node = rclpy.create_node("summit_xl_base")
    started = time.monotonic()
    received = []
    v = [0.0, 0.0, 0.0]
    pose = [0.0, 0.0, 0.0]

    def on_plain(m):
        v[:] = [m.linear.x, m.linear.y, m.angular.z]
        received.append({"t": time.monotonic() - started, "stamp": None, "v": list(v)})

    def on_stamped(m):
        v[:] = [m.twist.linear.x, m.twist.linear.y, m.twist.angular.z]
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        received.append({"t": time.monotonic() - started, "stamp": stamp, "v": list(v)})

    qos = QoSProfile(depth=10)
    if stamped:
        node.create_subscription(TwistStamped, twist_topic, on_stamped, qos)
    else:
        node.create_subscription(Twist, twist_topic, on_plain, qos)
    odom = node.create_publisher(Odometry, odom_topic, qos)
    last = [time.monotonic()]

    def tick():
        now = time.monotonic()
        dt = now - last[0]
        last[0] = now
        s, c = math.sin(pose[2]), math.cos(pose[2])
        pose[0] += (c * v[0] - s * v[1]) * dt
        pose[1] += (s * v[0] + c * v[1]) * dt
        pose[2] += v[2] * dt
        if now - started >= odometry_for:
            return
        m = Odometry()
        m.header.stamp = node.get_clock().now().to_msg()
        m.header.frame_id = "robot_odom"
        m.child_frame_id = "robot_base_footprint"
        m.pose.pose.position.x = pose[0]
        m.pose.pose.position.y = pose[1]
        m.pose.pose.orientation.z = math.sin(pose[2] / 2)
        m.pose.pose.orientation.w = math.cos(pose[2] / 2)
        m.twist.twist.linear.x = v[0]
        m.twist.twist.linear.y = v[1]
        m.twist.twist.angular.z = v[2]
        odom.publish(m)

    node.create_timer(0.02, tick)
    client = node.create_client(SetBool, enable_service)
    enable = {"future": None, "called_at": None, "outcome": None}
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    while time.monotonic() - started < duration:
        executor.spin_once(timeout_sec=0.01)
        elapsed = time.monotonic() - started
        if enable_at >= 0 and enable["future"] is None and elapsed >= enable_at:
            enable["called_at"] = elapsed
            enable["future"] = client.call_async(SetBool.Request(data=True))
        f = enable["future"]
        if f is not None and enable["outcome"] is None:
            if f.done():
                r = f.result()
                enable["outcome"] = {
                    "called_at": enable["called_at"],
                    "success": r.success,
                    "message": r.message,
                }
            elif elapsed - enable["called_at"] > 2.0:
                enable["outcome"] = {"called_at": enable["called_at"], "success": None, "message": None}
    if enable["future"] is not None:
        outcome = enable["outcome"] or {"called_at": enable["called_at"], "success": None, "message": None}
        with open(out + ".enable", "w") as f:
            json.dump(outcome, f)
    with open(out, "w") as f:
        for r in received:
            f.write(json.dumps(r) + "\n")
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
