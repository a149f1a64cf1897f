"""Message <-> numpy conversion in one place, with the checks that keep bad input out.

Every reader raises ``InputError`` (a ValueError) with a message that says what was wrong (the
joint's name, the expected length, the non-finite entry), for the node to log and drop.  Every
writer puts plain Python floats into messages.
"""

import math
from typing import Optional, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, UInt8MultiArray


class InputError(ValueError):
    """An incoming message the node refuses (it logs the reason and keeps its state)."""


class JointStateReader:
    """Extracts joints by name from sensor_msgs/JointState, in ``joint_names`` order.

    Args:
        joint_names: the joints this node controls, in the order of its arrays.
        strict: also refuse a message naming joints that are not configured.  Off by
            default: a real robot's joint_states carry other joints too (a gripper, a second
            arm), and those are simply not ours.

    A message is refused if a configured joint is missing, a name appears twice, array
    lengths disagree with the names, or a used position/velocity is not finite (an unused
    joint's values are not looked at).
    """

    def __init__(self, joint_names: Sequence[str], strict: bool = False):
        self.joint_names = tuple(joint_names)
        self.strict = strict
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError(f'joint_names {list(self.joint_names)} has duplicates')
        self._wanted = set(self.joint_names)
        self._cached_names = None
        self._cached_index = None

    def read(self, msg):
        """Return (positions (n,), velocities (n,) or None) [rad, rad/s] from ``msg``."""
        names = tuple(msg.name)
        if names != self._cached_names:
            self._cached_index = self._index(names)
            self._cached_names = names
        index = self._cached_index
        if len(msg.position) != len(names):
            raise InputError(f'joint_states has {len(names)} names but {len(msg.position)} '
                             'positions')
        positions = np.asarray(msg.position, dtype=float)[index]
        if not np.isfinite(positions).all():
            bad = [n for n, p in zip(self.joint_names, positions) if not math.isfinite(p)]
            raise InputError(f'joint_states position of {", ".join(bad)} is not finite')
        velocities = None
        if len(msg.velocity):
            if len(msg.velocity) != len(names):
                raise InputError(f'joint_states has {len(names)} names but '
                                 f'{len(msg.velocity)} velocities')
            velocities = np.asarray(msg.velocity, dtype=float)[index]
            if not np.isfinite(velocities).all():
                bad = [n for n, v in zip(self.joint_names, velocities) if not math.isfinite(v)]
                raise InputError(f'joint_states velocity of {", ".join(bad)} is not finite')
        return positions, velocities

    def _index(self, names):
        seen = set()
        for name in names:
            if name in seen:
                raise InputError(f'joint_states names joint {name!r} twice')
            seen.add(name)
        unknown = [n for n in names if n not in self._wanted]
        if unknown and self.strict:
            raise InputError(f'joint_states has unknown joint(s) {", ".join(unknown)}; '
                             f'expected {", ".join(self.joint_names)} (strict_joint_names)')
        missing = [n for n in self.joint_names if n not in seen]
        if missing:
            raise InputError(f'joint_states lacks joint(s) {", ".join(missing)}')
        return np.array([names.index(n) for n in self.joint_names])


def read_array(msg, length: int, what: str) -> np.ndarray:
    """Return msg.data as a finite float array of ``length``, or raise InputError."""
    data = np.asarray(msg.data, dtype=float)
    if data.shape != (length,):
        raise InputError(f'{what} has {data.size} entries, expected {length}')
    if not np.all(np.isfinite(data)):
        raise InputError(f'{what} {data.tolist()} is not finite')
    return data


def read_finite(values: Sequence[float], what: str) -> np.ndarray:
    """Return ``values`` as a finite float array, or raise InputError naming ``what``."""
    data = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(data)):
        raise InputError(f'{what} {data.tolist()} is not finite')
    return data


def labeled_layout(labels: Sequence[str]):
    """One-dimension layout whose label lists the entries, e.g. 'ee.x,ee.y,height.y'."""
    return [MultiArrayDimension(label=','.join(labels), size=len(labels), stride=len(labels))]


def float64_array(values, labels: Optional[Sequence[str]] = None) -> Float64MultiArray:
    """Float64MultiArray with plain floats (and a labelled layout when labels are given)."""
    msg = Float64MultiArray()
    if labels:
        msg.layout.dim = labeled_layout(labels)
    msg.data = [float(v) for v in values]
    return msg


def uint8_array(values, labels: Sequence[str]) -> UInt8MultiArray:
    """UInt8MultiArray with a labelled layout."""
    msg = UInt8MultiArray()
    msg.layout.dim = labeled_layout(labels)
    msg.data = bytes(int(v) for v in values)
    return msg


def is_zero_stamp(stamp: Time) -> bool:
    """Tell whether a stamp is the unset (0, 0) that many publishers (ros2 topic pub) send."""
    return stamp.sec == 0 and stamp.nanosec == 0


def stamp_ns(header) -> Optional[int]:
    """Return a header's stamp in nanoseconds, None for the unset (0, 0) stamp."""
    stamp = header.stamp
    if stamp.sec == 0 and stamp.nanosec == 0:
        return None
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def diagnostic_status(name: str, hardware_id: str, level: bytes, message: str,
                      values: dict) -> DiagnosticStatus:
    """DiagnosticStatus with key/values rendered as strings (numbers with %g)."""
    status = DiagnosticStatus(name=name, hardware_id=hardware_id, level=level, message=message)
    status.values = [KeyValue(key=k, value=(f'{v:.6g}' if isinstance(v, float) else str(v)))
                     for k, v in values.items()]
    return status
