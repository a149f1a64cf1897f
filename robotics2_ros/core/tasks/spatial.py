"""Tasks on the links of a serial arm (``SerialArm``), and the stack that orders them.

Every task of a link takes rows of the link's frame Jacobian in base axes (rows 0-2 the
linear velocity of the link's origin [m/s], rows 3-5 its angular velocity [rad/s]):

=============  ====  =======================================  ==========================
type           rows  value                                    labels
=============  ====  =======================================  ==========================
pose           6     origin position [m], rotation vector     x y z rx ry rz
position       3     origin position [m]                      x y z
orientation    3     rotation vector of the link [rad]        rx ry rz
position_x/y/z 1     one coordinate of the origin [m]         x, y or z
posture        n     the joint positions [rad or m]           the joint names
=============  ====  =======================================  ==========================

The angular rows are the angular velocity, not the derivative of the rotation vector: a
desired angular velocity is what a TwistStamped carries, and the orientation error (the
rotation vector of R_ref R^T, base axes) fed back through them converges for errors below pi.
``posture``'s Jacobian is the identity and its velocity ``gain (reference - q)``: the usual
lowest level, which spends the redundancy left over.
"""

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from robotics2_ros.core.arms.serial import rotation_vector, SerialArm
from robotics2_ros.core.solvers.velocity_ik import identity_jacobian

#: Task types of a serial arm, by the name users write in parameters.
SPATIAL_TASK_TYPES = ('pose', 'position', 'orientation', 'position_x', 'position_y',
                      'position_z', 'posture')
_ROWS = {'pose': slice(0, 6), 'position': slice(0, 3), 'orientation': slice(3, 6),
         'position_x': slice(0, 1), 'position_y': slice(1, 2), 'position_z': slice(2, 3)}
_LABELS = {'pose': ('x', 'y', 'z', 'rx', 'ry', 'rz'), 'position': ('x', 'y', 'z'),
           'orientation': ('rx', 'ry', 'rz'), 'position_x': ('x',), 'position_y': ('y',),
           'position_z': ('z',)}


@dataclass(frozen=True)
class LinkTask:
    """A task on link ``link``: the rows ``type`` names of its frame Jacobian.

    Attributes:
        name: the task's name (label prefix).
        type: one of ``SPATIAL_TASK_TYPES`` but ``posture``.
        link: a link of the arm's chain.

    """

    name: str
    type: str
    link: str

    def __post_init__(self):
        if self.type not in _ROWS:
            raise ValueError(f'task type {self.type!r} is not one of '
                             f'{", ".join(SPATIAL_TASK_TYPES)}')

    @property
    def dim(self) -> int:
        """Number of rows."""
        return len(_LABELS[self.type])

    @property
    def labels(self) -> tuple:
        """Component labels."""
        return _LABELS[self.type]

    @property
    def linear(self) -> bool:
        """Whether the task has linear rows (its desired velocity is a twist's linear part)."""
        return self.type != 'orientation'

    @property
    def angular(self) -> bool:
        """Whether the task has angular rows."""
        return self.type in ('pose', 'orientation')

    def value(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Task value from the link's pose in base axes: metres, then a rotation vector."""
        full = np.concatenate((position, rotation_vector(rotation)))
        return full[_ROWS[self.type]]

    def error(self, position, rotation, ref_position, ref_rotation) -> np.ndarray:
        """Return reference minus actual (base axes): position difference, rotvec of R_ref R^T."""
        full = np.concatenate((np.asarray(ref_position, float) - position,
                               rotation_vector(np.asarray(ref_rotation, float) @ rotation.T)))
        return full[_ROWS[self.type]]

    def jacobian(self, link_jacobian: np.ndarray) -> np.ndarray:
        """Task Jacobian: the task's rows of the link's (6, n) Jacobian in base axes."""
        return link_jacobian[_ROWS[self.type]]


@dataclass(frozen=True)
class PostureTask:
    """All joints towards ``reference`` [rad or m] with ``gain`` [1/s]: qdot_d = gain (ref - q)."""

    name: str
    joint_names: tuple
    reference: tuple
    gain: float = 1.0
    type = 'posture'
    link = None

    def __post_init__(self):
        if len(self.reference) != len(self.joint_names):
            raise ValueError(f'{self.name}.reference_positions has {len(self.reference)} '
                             f'values for {len(self.joint_names)} joints')
        if not np.all(np.isfinite(self.reference)):
            raise ValueError(f'{self.name}.reference_positions {list(self.reference)} is not '
                             'finite')
        if not (np.isfinite(self.gain) and self.gain >= 0.0):
            raise ValueError(f'{self.name}.gain = {self.gain!r} must be finite and >= 0')
        # Not a field: the array velocity() subtracts from, built once.
        object.__setattr__(self, '_reference', np.array(self.reference, dtype=float))

    @property
    def dim(self) -> int:
        """One row per joint."""
        return len(self.joint_names)

    @property
    def labels(self) -> tuple:
        """The joint names."""
        return tuple(self.joint_names)

    def velocity(self, q: np.ndarray) -> np.ndarray:
        """Return the posture's own task velocity [rad/s or m/s]: gain (reference - q)."""
        return self.gain * (self._reference - q)


def make_spatial_task(arm: SerialArm, name: str, task_type: str, link: Optional[str] = None,
                      reference: Sequence[float] = (), gain: float = 1.0):
    """Build the task ``name`` of ``task_type`` on ``link`` (a posture needs no link).

    Raises:
        ValueError: unknown type, a link off the chain, or a posture reference that is not
            one finite value per joint.

    """
    if task_type == 'posture':
        return PostureTask(name, arm.joint_names, tuple(float(v) for v in reference),
                           float(gain))
    if link not in arm.links:
        raise ValueError(f'{name}.link = {link!r} is not on the chain from {arm.links[0]} to '
                         f'{arm.links[-1]} ({", ".join(arm.links)})')
    return LinkTask(name, task_type, link)


class SpatialTaskStack:
    """Tasks of a serial arm in priority order (index 0 highest), one kinematics call per state.

    The same interface as the planar ``TaskStack`` where the control law uses it: ``arm``
    (``num_joints``), ``tasks``, ``dims``, ``labels``, ``jacobians(q)``.
    """

    def __init__(self, arm: SerialArm, tasks: Sequence):
        self.arm = arm
        self.tasks = tuple(tasks)
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise ValueError(f'task names {names} have duplicates')
        self.dims = tuple(t.dim for t in self.tasks)
        self.labels = tuple(f'{t.name}.{c}' for t in self.tasks for c in t.labels)
        self.links = tuple(dict.fromkeys(t.link for t in self.tasks if t.link is not None))
        # Per task: None (the identity) or (index into links, its rows of the link's Jacobian,
        # None for all six: no view to build).
        self._plan = tuple(None if t.link is None else
                           (self.links.index(t.link), None if t.type == 'pose' else _ROWS[t.type])
                           for t in self.tasks)
        # The shared identity: the recursive solver takes a posture level without an SVD.
        self._identity = identity_jacobian(arm.num_joints)

    def kinematics(self, q: np.ndarray, checked: bool = False, jacobians: bool = True):
        """Return the arm's ``LinkKinematics`` of every task link at q."""
        return self.arm.kinematics(q, self.links, checked, jacobians)

    def jacobians(self, q: np.ndarray, checked: bool = False) -> list:
        """Task Jacobians (dim, n), one per task, in base axes."""
        link_jacobians = self.arm.link_jacobians(q, self.links, checked)
        return [self._identity if step is None else link_jacobians[step[0]] if step[1] is None
                else link_jacobians[step[0]][step[1]] for step in self._plan]

    def values(self, q: np.ndarray) -> list:
        """Task values, one array per task (see the module docstring for units)."""
        q = self.arm.check_configuration(q)
        kin = self.kinematics(q, True, jacobians=False)
        return [q.copy() if t.link is None
                else t.value(kin.positions[t.link], kin.rotations[t.link]) for t in self.tasks]

    def own_velocities(self, q: np.ndarray) -> list:
        """Per task, the velocity it sets itself (a posture's), or None (it comes from a topic)."""
        return [t.velocity(q) if isinstance(t, PostureTask) else None for t in self.tasks]
