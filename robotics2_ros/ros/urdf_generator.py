"""URDF text of both arms (what the nodes publish on robot_description), from their parameters.

A text format, not math, so it lives beside the ROS plumbing; it imports no rclpy, so
``scripts/generate_urdf.py`` and the launch files run it without a ROS graph.

``planar_arm_urdf`` describes the n-link planar arm of ``planar_arm.PlanarArm``;
``rp_arm_urdf`` the RP arm of ``rp_dynamics.RPArmParams``.  The nodes publish these strings on
``robot_description``; ``scripts/generate_urdf.py`` writes the installed files
``urdf/planar_3r.urdf`` and ``urdf/rp_arm.urdf`` for the nodes' default parameters.

Conventions (URDF: metres, radians, kilograms; every frame's z axis normal to the plane):

* planar arm: root link ``base_link``; joint i (named ``joint_names[i]``) is revolute about z
  at the tip of link i - 1, and its URDF position is the *relative* (DH) angle
  ``theta_i = q_i - q_{i-1}`` of ``planar_arm`` (what robot_state_publisher expects).  Frame
  ``link<i>`` sits at the joint, its x axis along the link; fixed frames ``link<i>_tip`` at
  each tip, and ``end_effector`` at the last tip.  The exercise is kinematic (no masses), so
  the links carry visuals only.
* RP arm: root link ``base_link`` (as the planar arm: a viewer tells the arms apart by a
  frame prefix); ``rp_joint1`` revolute about z (position q1), then
  ``rp_joint2`` prismatic along the rotated x axis whose position is the exercise's q2, the
  distance of the end-effector from the joint-1 axis.  The ``rp_link2`` frame therefore *is*
  the end-effector frame (``p_ee = q2 (cos q1, sin q1)``), and the link-2 centre of mass,
  ``d`` behind the end-effector, is at ``(-d, 0, 0)`` in it: a constant offset in the link
  frame, so a rigid-body library computes ``b11 = I1 + m1 d_c1^2 + I2 + m2 (q2 - d)^2`` and
  ``b22 = m2``, the core's ``B(q)``, from the file.  Link 1 carries ``m1`` at ``(d_c1, 0, 0)``
  and ``I1`` about its centre of mass.  The line ``x = k`` is the fixed visual ``rp_line``.
  Inertias about the in-plane axes never act in planar motion; they are set equal to the
  z inertia, which keeps every inertia tensor physical (triangle inequality).

Numbers are written with ``repr`` (shortest round-trip form), so a parser reads back exactly
the floats the nodes use.
"""

from typing import Optional, Sequence
from xml.sax.saxutils import quoteattr

from robotics2_ros.core.arms.planar import PlanarArm
from robotics2_ros.core.rp_dynamics import Q1_LIMIT, RPArmParams

#: Radius [m] of the drawn links (visual only).
LINK_RADIUS = 0.03
#: Joint velocity and effort limits written into the URDF (URDF requires them; the nodes do
#: not enforce them) [rad/s or m/s, N m or N].
NOMINAL_VELOCITY_LIMIT = 10.0
NOMINAL_EFFORT_LIMIT = 100.0
#: Upper stroke of the prismatic joint as a multiple of k: the line is reachable for
#: ``cos q1 >= 1 / RP_STROKE_FACTOR`` (|q1| up to 84 deg).
RP_STROKE_FACTOR = 10.0


def _num(value) -> str:
    return repr(float(value))


def _xyz(x=0.0, y=0.0, z=0.0) -> str:
    return f'{_num(x)} {_num(y)} {_num(z)}'


def _material(name, rgba):
    return f'  <material name="{name}"><color rgba="{rgba}"/></material>\n'


def _bar_visual(length, offset, material, radius=LINK_RADIUS):
    """Cylinder along x from ``offset`` to ``offset + length`` [m] in its link frame."""
    return (f'    <visual>\n'
            f'      <origin xyz="{_xyz(offset + 0.5 * length)}" '
            f'rpy="0.0 1.5707963267948966 0.0"/>\n'
            f'      <geometry><cylinder radius="{_num(radius)}" length="{_num(length)}"/>'
            f'</geometry>\n'
            f'      <material name="{material}"/>\n'
            f'    </visual>\n')


def _inertial(mass, com_x, izz):
    return (f'    <inertial>\n'
            f'      <origin xyz="{_xyz(com_x)}" rpy="0.0 0.0 0.0"/>\n'
            f'      <mass value="{_num(mass)}"/>\n'
            f'      <inertia ixx="{_num(izz)}" ixy="0.0" ixz="0.0" iyy="{_num(izz)}" '
            f'iyz="0.0" izz="{_num(izz)}"/>\n'
            f'    </inertial>\n')


def _fixed(name, parent, child, x):
    return (f'  <joint name="{name}" type="fixed">\n'
            f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
            f'    <origin xyz="{_xyz(x)}" rpy="0.0 0.0 0.0"/>\n'
            f'  </joint>\n')


def planar_arm_urdf(link_lengths: Sequence[float] = (1.0, 1.0, 1.0),
                    joint_names: Optional[Sequence[str]] = None,
                    name: str = 'planar_3r') -> str:
    """Return the URDF (text) of the planar arm with ``link_lengths`` [m].

    Args:
        link_lengths: link lengths [m], base to tip (validated by ``PlanarArm``).
        joint_names: one name per joint, base to tip (default ``joint1..n``).
        name: the robot's name.

    Raises:
        ValueError: bad lengths, or a number of names different from the number of links.

    """
    arm = PlanarArm(tuple(link_lengths))
    n = arm.num_joints
    names = [f'joint{i + 1}' for i in range(n)] if joint_names is None else list(joint_names)
    if len(names) != n or len(set(names)) != n:
        raise ValueError(f'joint_names {names} must be {n} distinct names, one per link')
    parts = [f'<?xml version="1.0"?>\n<robot name={quoteattr(name)}>\n',
             '  <!-- Generated by robotics2_ros.ros.urdf_generator: do not edit. -->\n',
             _material('link', '0.2 0.4 0.8 1.0'), _material('joint', '0.1 0.1 0.1 1.0'),
             '  <link name="base_link">\n'
             '    <visual>\n      <geometry><cylinder radius="0.08" length="0.04"/></geometry>\n'
             '      <material name="joint"/>\n    </visual>\n  </link>\n']
    parent, offset = 'base_link', 0.0
    for i, (joint, length) in enumerate(zip(names, arm.link_lengths), start=1):
        link = f'link{i}'
        parts.append(
            f'  <joint name={quoteattr(joint)} type="revolute">\n'
            f'    <parent link="{parent}"/>\n    <child link="{link}"/>\n'
            f'    <origin xyz="{_xyz(offset)}" rpy="0.0 0.0 0.0"/>\n'
            f'    <axis xyz="0.0 0.0 1.0"/>\n'
            f'    <limit lower="-3.141592653589793" upper="3.141592653589793" '
            f'effort="{_num(NOMINAL_EFFORT_LIMIT)}" velocity="{_num(NOMINAL_VELOCITY_LIMIT)}"/>\n'
            f'  </joint>\n'
            f'  <link name="{link}">\n{_bar_visual(length, 0.0, "link")}  </link>\n')
        tip = 'end_effector' if i == n else f'{link}_tip'
        parts.append(f'  <link name="{tip}"/>\n')
        parts.append(_fixed(f'{link}_tip_joint', link, tip, length))
        parent, offset = link, length
    parts.append('</robot>\n')
    return ''.join(parts)


def rp_arm_urdf(params: RPArmParams, name: str = 'rp_arm') -> str:
    """Return the URDF (text) of the RP arm of ``params`` (see the module docstring).

    Gravity is not part of a URDF (a simulator or the dynamics library sets it).
    """
    k = params.line_x
    d = params.link2_com_offset
    stroke = RP_STROKE_FACTOR * k
    body = max(2.0 * abs(d), 0.1 * k)   # drawn length of link 2, centred on its centre of mass
    parts = [f'<?xml version="1.0"?>\n<robot name={quoteattr(name)}>\n',
             '  <!-- Generated by robotics2_ros.ros.urdf_generator: do not edit. -->\n',
             _material('link', '0.8 0.4 0.1 1.0'), _material('slider', '0.3 0.3 0.3 1.0'),
             _material('line', '0.1 0.7 0.2 1.0'),
             '  <link name="base_link">\n'
             '    <visual>\n      <geometry><cylinder radius="0.08" length="0.04"/></geometry>\n'
             '      <material name="slider"/>\n    </visual>\n  </link>\n',
             # The line x = k, drawn 4 k long across the reachable part of the plane.
             '  <link name="rp_line">\n    <visual>\n'
             f'      <geometry><box size="{_xyz(0.01, 4.0 * k, 0.01)}"/></geometry>\n'
             '      <material name="line"/>\n    </visual>\n  </link>\n',
             _fixed('rp_line_joint', 'base_link', 'rp_line', k),
             '  <joint name="rp_joint1" type="revolute">\n'
             '    <parent link="base_link"/>\n    <child link="rp_link1"/>\n'
             '    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>\n'
             '    <axis xyz="0.0 0.0 1.0"/>\n'
             f'    <limit lower="{_num(-Q1_LIMIT)}" upper="{_num(Q1_LIMIT)}" '
             f'effort="{_num(NOMINAL_EFFORT_LIMIT)}" velocity="{_num(NOMINAL_VELOCITY_LIMIT)}"/>\n'
             '  </joint>\n',
             '  <link name="rp_link1">\n',
             _inertial(params.link1_mass, params.link1_com_distance, params.link1_inertia),
             _bar_visual(stroke, 0.0, 'slider', radius=0.5 * LINK_RADIUS),
             '  </link>\n',
             '  <joint name="rp_joint2" type="prismatic">\n'
             '    <parent link="rp_link1"/>\n    <child link="rp_link2"/>\n'
             '    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>\n'
             '    <axis xyz="1.0 0.0 0.0"/>\n'
             f'    <limit lower="0.0" upper="{_num(stroke)}" '
             f'effort="{_num(NOMINAL_EFFORT_LIMIT)}" velocity="{_num(NOMINAL_VELOCITY_LIMIT)}"/>\n'
             '  </joint>\n',
             '  <link name="rp_link2">\n',
             _inertial(params.link2_mass, -d, params.link2_inertia),
             _bar_visual(body, -d - 0.5 * body, 'link'),
             '  </link>\n',
             '  <link name="rp_end_effector"/>\n',
             _fixed('rp_end_effector_joint', 'rp_link2', 'rp_end_effector', 0.0),
             '</robot>\n']
    return ''.join(parts)
