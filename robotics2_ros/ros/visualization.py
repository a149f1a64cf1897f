"""What the ROS viewers draw: ``robot_description`` and the ``markers`` of the arms.

``robot_description`` (std_msgs/String) is published once, reliable and transient local with
depth 1, as robot_state_publisher publishes it, so a subscriber that joins later still gets
the model of the running node.  ``markers`` (visualization_msgs/MarkerArray) carry the stamp
of the joint_states they draw and the node's ``frame_id``; their points come from the core's
forward kinematics (base frame, metres).  ``MarkerGate`` keeps them off the hot path: at most
``markers_rate_hz`` arrays per second of wall time, none at 0.
"""

import math
import time

from geometry_msgs.msg import Point
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from robotics2_ros.ros.parameters import ParameterSpec

#: QoS of ``robot_description`` (robot_state_publisher's).
ROBOT_DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
LINE_WIDTH = 0.04       # m
JOINT_DIAMETER = 0.08   # m
#: Length of the force arrow per newton [m/N].
FORCE_SCALE = 0.05
#: Length of a task frame's axes [m].
FRAME_AXIS = 0.1

#: Singularity levels (diagnostic_msgs' OK, WARN, ERROR) -> link colour (RGBA).
LEVEL_COLOURS = {0: (0.2, 0.4, 0.9, 1.0), 1: (1.0, 0.6, 0.0, 1.0), 2: (0.9, 0.1, 0.1, 1.0)}
REFERENCE_COLOUR = (0.1, 0.8, 0.2, 0.8)
LINE_COLOUR = (0.1, 0.7, 0.2, 1.0)
FORCE_COLOUR = (0.8, 0.1, 0.8, 1.0)
#: The constraint plane's colour (translucent, so the arm shows through it).
CONSTRAINT_COLOUR = (0.1, 0.7, 0.2, 0.4)
#: Width of the drawn plane and length of the drawn line [m].
CONSTRAINT_SIZE = 1.0


def marker_specs(default_rate_hz=10.0):
    """Return the ``markers_rate_hz`` parameter (shared by the nodes that draw)."""
    return [ParameterSpec('markers_rate_hz', default_rate_hz,
                          'largest rate of the markers array (wall time); 0 = no markers',
                          unit='Hz', low=0.0, high=1000.0)]


def publish_robot_description(node, urdf: str):
    """Create the ``robot_description`` publisher of ``node``, publish ``urdf``, return it."""
    publisher = node.create_publisher(String, 'robot_description', ROBOT_DESCRIPTION_QOS)
    publisher.publish(String(data=urdf))
    return publisher


class MarkerGate:
    """Say when the next markers array is due: at most ``rate_hz`` per wall second (0: never).

    ``due()`` costs one clock read and a comparison, so the per-message callback pays almost
    nothing when no array is due.
    """

    def __init__(self, rate_hz: float):
        self.next_time = -math.inf
        self.set_rate(rate_hz)

    def set_rate(self, rate_hz: float):
        """Change the rate [Hz]; 0 turns the markers off."""
        self.period = 1.0 / rate_hz if rate_hz > 0.0 else None

    def due(self) -> bool:
        """Return True (and start a new period) if an array should be published now."""
        if self.period is None:
            return False
        now = time.monotonic()
        if now < self.next_time:
            return False
        self.next_time = now + self.period
        return True


def _point(xy):
    return Point(x=float(xy[0]), y=float(xy[1]), z=0.0)


def _marker(stamp, frame_id, ns, marker_id, kind, colour, scale):
    marker = Marker()
    marker.header.stamp = stamp
    marker.header.frame_id = frame_id
    marker.ns = ns
    marker.id = marker_id
    marker.type = kind
    marker.action = Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.scale.x, marker.scale.y, marker.scale.z = scale
    marker.color = ColorRGBA(r=colour[0], g=colour[1], b=colour[2], a=colour[3])
    return marker


def planar_arm_markers(points, level, reference, stamp, frame_id, ns='arm3r'):
    """MarkerArray of the planar arm.

    Args:
        points: base and link-tip positions [m], shape (n + 1, 2), base frame
            (``PlanarArm.joint_positions``).
        level: singularity level (0 OK, 1 WARN, 2 ERROR) for the links' colour.
        reference: end-effector reference (x, y) [m], or None (its marker is deleted).
        stamp: builtin_interfaces/Time of the joint_states drawn.
        frame_id: frame of the points.
        ns: marker namespace.

    Markers: id 0 LINE_STRIP through the joints to the tip, id 1 SPHERE_LIST on the joints and
    the tip, id 2 SPHERE at the reference.

    """
    colour = LEVEL_COLOURS.get(level, LEVEL_COLOURS[2])
    links = _marker(stamp, frame_id, ns, 0, Marker.LINE_STRIP, colour, (LINE_WIDTH, 0.0, 0.0))
    links.points = [_point(p) for p in points]
    joints = _marker(stamp, frame_id, ns, 1, Marker.SPHERE_LIST, (0.1, 0.1, 0.1, 1.0),
                     (JOINT_DIAMETER,) * 3)
    joints.points = list(links.points)
    target = _marker(stamp, frame_id, ns, 2, Marker.SPHERE, REFERENCE_COLOUR,
                     (1.5 * JOINT_DIAMETER,) * 3)
    if reference is None:
        target.action = Marker.DELETE
    else:
        target.pose.position = _point(reference)
    return MarkerArray(markers=[links, joints, target])


def serial_arm_markers(points, frames, level, stamp, frame_id, ns='serial_arm'):
    """MarkerArray of a URDF arm's chain and its task frames.

    Args:
        points: origins of the chain's links, base to tip [m], shape (k, 3), base_link axes.
        frames: per task link, (origin (3,) [m], rotation (3, 3)) in base_link axes.
        level: singularity level (0 OK, 1 WARN, 2 ERROR) for the chain's colour.
        stamp: builtin_interfaces/Time of the joint_states drawn.
        frame_id: frame of the points (base_link).
        ns: marker namespace.

    Markers: id 0 LINE_STRIP through the link origins, id 1 LINE_LIST of each task frame's
    axes (x red, y green, z blue, ``FRAME_AXIS`` m long).

    """
    colour = LEVEL_COLOURS.get(level, LEVEL_COLOURS[2])
    chain = _marker(stamp, frame_id, ns, 0, Marker.LINE_STRIP, colour,
                    (0.5 * LINE_WIDTH, 0.0, 0.0))
    chain.points = [_point3(p) for p in points]
    axes = _marker(stamp, frame_id, ns, 1, Marker.LINE_LIST, (1.0, 1.0, 1.0, 1.0),
                   (0.25 * LINE_WIDTH, 0.0, 0.0))
    for origin, rotation in frames:
        for k, rgb in enumerate(((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))):
            axes.points += [_point3(origin), _point3(origin + FRAME_AXIS * rotation[:, k])]
            axes.colors += [ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0)] * 2
    return MarkerArray(markers=[chain, axes])


def _point3(xyz):
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def _quaternion_from_z(direction):
    """Return (x, y, z, w) of the least rotation taking the z axis onto unit ``direction``."""
    # The half-way quaternion (w = 1 + z.d, xyz = z x d), normalised; d = -z: pi about x.
    w = 1.0 + float(direction[2])
    if w < 1e-12:
        return 1.0, 0.0, 0.0, 0.0
    q = (-float(direction[1]), float(direction[0]), 0.0, w)
    norm = math.sqrt(sum(v * v for v in q))
    return tuple(v / norm for v in q)


def constraint_markers(constraint, position, force, stamp, frame_id, ns='constraint'):
    """Markers of a plane or line that holds a link, and of the force it exerts on the link.

    Args:
        constraint: ``robotics2_ros.core.constrained.constraints.Constraint`` (base axes).
        position: the held link's origin (3,) [m].
        force: the force (3,) [N] of the surface on the link (``rows^T lambda``).
        stamp: builtin_interfaces/Time of the joint_states drawn.
        frame_id: frame of the points (base_link).
        ns: marker namespace.

    Markers: id 0 the plane as a thin CUBE (``CONSTRAINT_SIZE`` wide, ``LINE_WIDTH / 4``
    thick) or the line as a LINE_LIST (``CONSTRAINT_SIZE`` long), centred at the point of it
    nearest the link; id 1 ARROW from the link along the force, ``FORCE_SCALE`` m per N.

    """
    centre = constraint.project_point(position)
    if constraint.kind == 'plane':
        surface = _marker(stamp, frame_id, ns, 0, Marker.CUBE, CONSTRAINT_COLOUR,
                          (CONSTRAINT_SIZE, CONSTRAINT_SIZE, 0.25 * LINE_WIDTH))
        surface.pose.position = _point3(centre)
        o = surface.pose.orientation
        o.x, o.y, o.z, o.w = _quaternion_from_z(constraint.rows[0])
    else:
        surface = _marker(stamp, frame_id, ns, 0, Marker.LINE_LIST, LINE_COLOUR,
                          (0.5 * LINE_WIDTH, 0.0, 0.0))
        half = 0.5 * CONSTRAINT_SIZE * constraint.direction
        surface.points = [_point3(centre - half), _point3(centre + half)]
    arrow = _marker(stamp, frame_id, ns, 1, Marker.ARROW, FORCE_COLOUR,
                    (0.5 * LINE_WIDTH, LINE_WIDTH, 0.0))
    arrow.points = [_point3(position),
                    _point3([p + FORCE_SCALE * f for p, f in zip(position, force)])]
    return [surface, arrow]


def rp_arm_markers(ee, line_x, force, stamp, frame_id, ns='rp'):
    """MarkerArray of the RP arm on the line x = k.

    Args:
        ee: end-effector position (x, y) [m], base frame (``RPArm.end_effector_position``).
        line_x: k [m].
        force: force (fx, fy) [N] of the line on the end-effector, base frame.
        stamp: builtin_interfaces/Time of the joint_states drawn.
        frame_id: frame of the points.
        ns: marker namespace.

    Markers: id 0 LINE_STRIP base -> end-effector, id 1 SPHERE_LIST on both, id 2 LINE_LIST
    the line x = k (y from -2k to 2k), id 3 ARROW from the end-effector along the force,
    ``FORCE_SCALE`` m per N.

    """
    arm = _marker(stamp, frame_id, ns, 0, Marker.LINE_STRIP, (0.8, 0.4, 0.1, 1.0),
                  (LINE_WIDTH, 0.0, 0.0))
    arm.points = [_point((0.0, 0.0)), _point(ee)]
    joints = _marker(stamp, frame_id, ns, 1, Marker.SPHERE_LIST, (0.1, 0.1, 0.1, 1.0),
                     (JOINT_DIAMETER,) * 3)
    joints.points = list(arm.points)
    line = _marker(stamp, frame_id, ns, 2, Marker.LINE_LIST, LINE_COLOUR,
                   (0.5 * LINE_WIDTH, 0.0, 0.0))
    line.points = [_point((line_x, -2.0 * line_x)), _point((line_x, 2.0 * line_x))]
    arrow = _marker(stamp, frame_id, ns, 3, Marker.ARROW, FORCE_COLOUR,
                    (0.5 * LINE_WIDTH, LINE_WIDTH, 0.0))
    arrow.points = [_point(ee), _point((ee[0] + FORCE_SCALE * force[0],
                                        ee[1] + FORCE_SCALE * force[1]))]
    return MarkerArray(markers=[arm, joints, line, arrow])
