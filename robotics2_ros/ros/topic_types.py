"""Publishers of the wrong message type on a node's input topics, found from the ROS graph.

DDS never matches a publisher and a subscription of different types: a geometry_msgs/Twist
sent on a TwistStamped topic (what teleop tools send by default) is simply never received, and
nothing on either side says so.  The graph knows every publisher's type.
"""

from typing import List, Sequence


def type_name(msg_type) -> str:
    """'geometry_msgs/msg/TwistStamped' for the class ``TwistStamped``."""
    module = msg_type.__module__.split('.')
    return f'{module[0]}/{module[1]}/{msg_type.__name__}'


def wrong_type_publishers(node, subscriptions: Sequence) -> List[str]:
    """One sentence per publisher whose type differs from the subscription's on its topic."""
    problems = []
    for sub in subscriptions:
        expected = type_name(sub.msg_type)
        for info in node.get_publishers_info_by_topic(sub.topic_name):
            if info.topic_type != expected:
                problems.append(
                    f'{sub.topic_name} has a publisher of {info.topic_type} (node '
                    f'{info.node_namespace.rstrip("/")}/{info.node_name}); this node takes '
                    f'{expected} there, so its messages are never received')
    return problems
