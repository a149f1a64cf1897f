"""A URDF description (robot_description) -> the controlled chain and its ``SerialArm``.

``load_chain(xml, base_link, tip_link)`` reads the tree from the XML (links, joints, their
types, mimic tags and ``<limit>``), picks the chain and refuses what the suite cannot control,
each time with a ``UrdfError`` that names the culprit:

* malformed XML, or no single root link;
* an unknown ``base_link`` or ``tip_link``, or a tip that is not below the base;
* no ``tip_link`` where the tree below the base branches into several movable chains (a hand
  with fingers): the branches are named;
* a mimic, floating or planar joint on the chain.

The controlled joints are the movable joints (revolute, continuous, prismatic) from base to
tip, in that order.  ``tip_link`` defaults to the end of the only movable chain: the last
link reached by following, from the base, the only branch that still holds a movable joint,
and then fixed joints while they do not branch.  Position limits come from ``<limit lower
upper>`` of revolute and prismatic joints (a continuous joint has none, whatever its tag
says), velocity limits from ``velocity``; ros2_control's ``joint_limits.<joint>.*`` parameters
override them in the nodes.  Pinocchio builds the kinematics; every joint off the chain is
locked at its neutral position (those joints move no link of the chain relative to the base).
"""

from dataclasses import dataclass
import math
from typing import Optional
import xml.etree.ElementTree as ElementTree

import pinocchio as pin

from robotics2_ros.core.arms.serial import SerialArm
from robotics2_ros.core.joint_limits import JointLimits

MOVABLE = ('revolute', 'continuous', 'prismatic')
KNOWN_TYPES = MOVABLE + ('fixed', 'floating', 'planar')


class UrdfError(ValueError):
    """A description the suite cannot use; the message names the link or joint."""


@dataclass(frozen=True)
class UrdfJoint:
    """One joint of the tree: its type, parent and child links, mimic tag and limits."""

    name: str
    type: str
    parent: str
    child: str
    mimic: Optional[str]
    lower: float
    upper: float
    velocity: float


@dataclass(frozen=True)
class UrdfChain:
    """The controlled chain of a description.

    Attributes:
        arm: the ``SerialArm`` of the chain (Pinocchio model of its joints alone).
        base_link, tip_link: its ends.
        joint_names: the controlled joints, base to tip.
        links: the links from base to tip (the links a task may name).
        limits: one ``JointLimits`` per controlled joint, from the URDF.
        movable_joints: every movable joint of the description, in document order (what a
            simulator publishes in joint_states).
        continuous: per controlled joint, True for a continuous joint.

    """

    arm: SerialArm
    base_link: str
    tip_link: str
    joint_names: tuple
    links: tuple
    limits: tuple
    movable_joints: tuple
    continuous: tuple


def parse_tree(xml: str) -> tuple:
    """Return (robot name, links, joints by name) of a URDF text, or raise ``UrdfError``."""
    try:
        root = ElementTree.fromstring(xml)
    except ElementTree.ParseError as err:
        raise UrdfError(f'robot_description is not well-formed XML: {err}') from None
    if root.tag != 'robot':
        raise UrdfError(f'robot_description has root element <{root.tag}>, not <robot>')
    links = [link.get('name') for link in root.findall('link')]
    if not links or None in links:
        raise UrdfError('robot_description has no <link>, or a <link> without a name')
    joints = {}
    for element in root.findall('joint'):
        joint = _read_joint(element)
        if joint.name in joints:
            raise UrdfError(f'joint {joint.name!r} is defined twice')
        joints[joint.name] = joint
    known = set(links)
    for joint in joints.values():
        for end in (joint.parent, joint.child):
            if end not in known:
                raise UrdfError(f'joint {joint.name!r} names the unknown link {end!r}')
    return root.get('name', ''), links, joints


def _read_joint(element) -> UrdfJoint:
    name = element.get('name')
    kind = element.get('type')
    parent, child = element.find('parent'), element.find('child')
    if not name or kind not in KNOWN_TYPES or parent is None or child is None:
        raise UrdfError(f'joint {name!r} (type {kind!r}) needs a name, a type among '
                        f'{", ".join(KNOWN_TYPES)}, a <parent> and a <child>')
    mimic = element.find('mimic')
    limit = element.find('limit')
    lower = upper = velocity = math.nan
    if limit is not None:
        try:
            lower = float(limit.get('lower', 0.0))
            upper = float(limit.get('upper', 0.0))
            velocity = float(limit.get('velocity', math.nan))
        except ValueError:
            raise UrdfError(f'joint {name!r} has a <limit> that is not numeric') from None
    return UrdfJoint(name, kind, parent.get('link'), child.get('link'),
                     None if mimic is None else mimic.get('joint', ''), lower, upper, velocity)


def load_chain(xml: str, base_link: str = '', tip_link: str = '') -> UrdfChain:
    """Return the controlled chain of the description (see the module docstring).

    Args:
        xml: the URDF text (robot_description).
        base_link: the chain's base; '' for the URDF's root link.
        tip_link: the chain's tip; '' for the end of the only movable chain.

    Raises:
        UrdfError: naming what is wrong.

    """
    _, links, joints = parse_tree(xml)
    by_child = {}
    for joint in joints.values():
        if joint.child in by_child:
            raise UrdfError(f'link {joint.child!r} has two parent joints '
                            f'({by_child[joint.child].name}, {joint.name})')
        by_child[joint.child] = joint
    roots = [link for link in links if link not in by_child]
    if len(roots) != 1:
        raise UrdfError(f'robot_description must have one root link, it has {roots}')
    children = {link: [] for link in links}
    for joint in joints.values():
        children[joint.parent].append(joint)
    # One parent per link and one root: a link the root does not reach lies on a cycle.
    reached, todo = {roots[0]}, [roots[0]]
    while todo:
        for joint in children[todo.pop()]:
            if joint.child not in reached:
                reached.add(joint.child)
                todo.append(joint.child)
    if len(reached) != len(links):
        cut = sorted(set(links) - reached)
        raise UrdfError(f'links {cut} are not below the root link {roots[0]!r}: their joints '
                        'form a cycle')
    base = base_link or roots[0]
    if base not in children:
        raise UrdfError(f'base_link {base!r} is not a link of the description')
    tip = tip_link or _default_tip(base, children)
    if tip not in children:
        raise UrdfError(f'tip_link {tip!r} is not a link of the description')
    path = []  # joints from tip up to base
    link = tip
    while link != base:
        joint = by_child.get(link)
        if joint is None:
            raise UrdfError(f'tip_link {tip!r} is not below base_link {base!r}')
        path.append(joint)
        link = joint.parent
    path.reverse()
    chain_links = (base,) + tuple(j.child for j in path)
    chain = [j for j in path if j.type != 'fixed']
    for joint in chain:
        if joint.mimic is not None:
            raise UrdfError(f'joint {joint.name!r} on the chain mimics {joint.mimic!r}: mimic '
                            'joints cannot be controlled')
        if joint.type not in MOVABLE:
            raise UrdfError(f'joint {joint.name!r} on the chain is {joint.type}: only '
                            'revolute, continuous and prismatic joints can be controlled')
    if not chain:
        raise UrdfError(f'no movable joint between base_link {base!r} and tip_link {tip!r}')
    arm = SerialArm(_chain_model(xml, [j.name for j in chain]), base, chain_links)
    return UrdfChain(
        arm=arm, base_link=base, tip_link=tip, joint_names=tuple(j.name for j in chain),
        links=chain_links, limits=tuple(_limits(j) for j in chain),
        movable_joints=tuple(j.name for j in joints.values() if j.type in MOVABLE),
        continuous=tuple(j.type == 'continuous' for j in chain))


def _default_tip(base: str, children: dict) -> str:
    """Return the end of the only movable chain below ``base`` (UrdfError where it branches)."""
    def movable_below(joint) -> bool:
        return joint.type in MOVABLE or any(movable_below(j) for j in children[joint.child])
    link = base
    while True:
        branches = [j for j in children[link] if movable_below(j)]
        if len(branches) > 1:
            raise UrdfError(
                f'the tree branches at link {link!r} into movable chains '
                f'({", ".join(j.child for j in branches)}): set tip_link')
        if branches:
            link = branches[0].child
        elif len(children[link]) == 1:  # fixed links on, while they do not branch
            link = children[link][0].child
        else:
            return link


def _chain_model(xml: str, joint_names: list):
    """Pinocchio's model of the chain: every other joint locked at its neutral position."""
    # Pinocchio cannot lock a joint named like a link (two frames match the name): such joints
    # are renamed in the text it reads, and their names restored in the model.
    root = ElementTree.fromstring(xml)
    links = {link.get('name') for link in root.findall('link')}
    renamed = {}
    for element in root.iter():
        for key in ('name', 'joint'):
            name = element.get(key)
            if element.tag in ('joint', 'mimic') and name in links:
                renamed[f'{name}__joint'] = name
                element.set(key, f'{name}__joint')
    try:
        full = pin.buildModelFromXML(ElementTree.tostring(root, encoding='unicode')
                                     if renamed else xml)
    except (ValueError, RuntimeError) as err:
        raise UrdfError(f'Pinocchio cannot build the description: {err}') from None
    lock = [i for i in range(1, full.njoints)
            if renamed.get(full.names[i], full.names[i]) not in joint_names]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    for i in range(1, model.njoints):
        model.names[i] = renamed.get(model.names[i], model.names[i])
    built = [model.names[i] for i in range(1, model.njoints)]
    if built != list(joint_names):
        raise UrdfError(f'Pinocchio ordered the chain {built}, expected {joint_names}')
    return model


def _limits(joint: UrdfJoint) -> JointLimits:
    bounded = (joint.type in ('revolute', 'prismatic') and math.isfinite(joint.lower)
               and math.isfinite(joint.upper) and joint.lower < joint.upper)
    fast = math.isfinite(joint.velocity) and joint.velocity > 0.0
    return JointLimits(
        has_position_limits=bounded,
        min_position=joint.lower if bounded else -math.inf,
        max_position=joint.upper if bounded else math.inf,
        has_velocity_limits=fast, max_velocity=joint.velocity if fast else math.inf,
        has_acceleration_limits=False, max_acceleration=math.inf)
