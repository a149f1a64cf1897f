"""Flood a topic with TwistStamped messages at a given rate from its own process.

    python flood_publisher.py TOPIC RATE_HZ SECONDS

Prints the number of messages published as its last line.
"""

import sys
import time

from geometry_msgs.msg import TwistStamped
import rclpy


def main():
    topic, rate, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node('flood_publisher')
    pub = node.create_publisher(TwistStamped, topic, 10)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    msg = TwistStamped()
    msg.twist.linear.x = 0.01
    period = 1.0 / rate
    count = 0
    start = time.monotonic()
    end = start + seconds
    next_batch = start
    while True:
        now = time.monotonic()
        if now >= end:
            break
        # Publish in batches of 10 so the loop overhead does not cap the rate.
        if now >= next_batch:
            msg.header.stamp = node.get_clock().now().to_msg()
            for _ in range(10):
                pub.publish(msg)
            count += 10
            next_batch += 10 * period
        else:
            time.sleep(min(next_batch - now, 0.001))
    print(f'published {count} in {time.monotonic() - start:.2f} s', flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    main()
