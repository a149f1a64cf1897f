"""Task functions x = f(q) of a planar arm with their analytic Jacobians.

A task is a small object with a name, a dimension, ``value(q)`` and ``jacobian(q)``, both with
respect to the exercise's absolute link angles q.  Adding a task means adding a class, not an
``if`` branch anywhere else.  ``TaskStack`` orders tasks by priority and expresses their
Jacobians in the joint convention the controller works in.
"""

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from robotics2_ros.core.arms.planar import (
    ABSOLUTE, check_convention, PlanarArm, relative_to_absolute, relative_to_absolute_map)


class Task:
    """Base class: a differentiable map from absolute link angles q [rad] to task space."""

    name = 'task'
    dim = 0
    labels: tuple = ()

    def value(self, q: np.ndarray) -> np.ndarray:
        """Task value f(q), shape (dim,)."""
        raise NotImplementedError

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Analytic Jacobian df/dq, shape (dim, n)."""
        raise NotImplementedError


@dataclass(frozen=True)
class LinkTipPosition(Task):
    """Planar position (x, y) [m] of the tip of link ``link`` (1-based) in the base frame.

    With ``link = n`` this is the exercise's end-effector task p = f1(q), Jacobian J1 (2, n).
    Task type ``position``.
    """

    arm: PlanarArm
    link: int
    name: str = 'ee'

    dim = 2
    labels = ('x', 'y')

    def __post_init__(self):
        _check_link(self.arm, self.link)

    def value(self, q):
        """Tip position [m], shape (2,)."""
        return self.arm.link_tip_positions(q)[self.link - 1]

    def jacobian(self, q):
        """Jacobian [m/rad], shape (2, n)."""
        return self.arm.link_tip_jacobian(q, self.link)


@dataclass(frozen=True)
class LinkTipCoordinate(Task):
    """One coordinate, x or y [m], of the tip of link ``link`` (1-based) in the base frame.

    Task types ``position_x`` and ``position_y``: the matching row of the tip Jacobian.
    """

    arm: PlanarArm
    link: int
    axis: str = 'y'
    name: str = 'height'

    dim = 1

    def __post_init__(self):
        _check_link(self.arm, self.link)
        if self.axis not in ('x', 'y'):
            raise ValueError(f'axis {self.axis!r} is not x or y')

    @property
    def labels(self):
        """The component's label: the axis."""
        return (self.axis,)

    @property
    def _row(self):
        return 0 if self.axis == 'x' else 1

    def value(self, q):
        """Tip coordinate [m], shape (1,)."""
        row = self._row
        return self.arm.link_tip_positions(q)[self.link - 1, row:row + 1]

    def jacobian(self, q):
        """Jacobian [m/rad], shape (1, n)."""
        row = self._row
        return self.arm.link_tip_jacobian(q, self.link)[row:row + 1]


@dataclass(frozen=True)
class LinkTipHeight(LinkTipCoordinate):
    """Height y [m] of the tip of link ``link`` (1-based) in the base frame.

    With ``link = 2`` this is the exercise's y_a = f2(q) = sin q1 + sin q2 (unit links), whose
    Jacobian J2 = (cos q1, cos q2, 0) is the y row of the tip Jacobian.
    """

    link: int = 2
    axis: str = 'y'
    name: str = 'height'


@dataclass(frozen=True)
class LinkOrientation(Task):
    """Absolute angle [rad] of link ``link`` (1-based) from the x0 axis: task ``orientation``.

    In absolute link angles it is q_link itself, so its Jacobian is the unit row e_link; in
    relative joint angles it is theta_1 + ... + theta_link (a row of ones up to the link).
    """

    arm: PlanarArm
    link: int
    name: str = 'orientation'

    dim = 1
    labels = ('angle',)

    def __post_init__(self):
        _check_link(self.arm, self.link)

    def value(self, q):
        """Link angle [rad], shape (1,)."""
        return np.asarray(q, dtype=float)[self.link - 1:self.link]

    def jacobian(self, q):
        """Jacobian [rad/rad], shape (1, n)."""
        jac = np.zeros((1, self.arm.num_joints))
        jac[0, self.link - 1] = 1.0
        return jac


def _check_link(arm: PlanarArm, link: int) -> None:
    if not 1 <= int(link) <= arm.num_joints:
        raise ValueError(f'link {link} is not between 1 and {arm.num_joints}')


#: Task types a stack can be built from, by the name users write in parameters.
TASK_TYPES = ('position', 'position_x', 'position_y', 'orientation')


def make_task(arm: PlanarArm, name: str, task_type: str, link: int) -> Task:
    """Build the task ``name`` of type ``task_type`` (``TASK_TYPES``) on link ``link``.

    Raises:
        ValueError: unknown type, or a link that is not 1..n.

    """
    if task_type == 'position':
        return LinkTipPosition(arm, link, name)
    if task_type in ('position_x', 'position_y'):
        return LinkTipCoordinate(arm, link, task_type[-1], name)
    if task_type == 'orientation':
        return LinkOrientation(arm, link, name)
    raise ValueError(f'task type {task_type!r} is not one of {", ".join(TASK_TYPES)}')


def ee_and_height_tasks(arm: PlanarArm, height_link: int = 2) -> tuple:
    """Return the exercise's two tasks by priority: end-effector position, then link-tip height."""
    return (LinkTipPosition(arm, arm.num_joints, 'ee'), LinkTipHeight(arm, height_link))


def is_exercise_stack(tasks: Sequence[Task]) -> bool:
    """Tell whether ``tasks`` has the exercise's shape: tip of link n, then a tip height."""
    return (len(tasks) == 2 and type(tasks[0]) is LinkTipPosition
            and tasks[0].link == tasks[0].arm.num_joints
            and isinstance(tasks[1], LinkTipCoordinate) and tasks[1].axis == 'y')


class TaskStack:
    """Tasks in priority order (index 0 highest), evaluated in a chosen joint convention.

    Args:
        arm: the arm geometry.
        tasks: tasks, highest priority first.
        convention: ``absolute`` (exercise) or ``relative`` (DH); the configuration passed to
            the methods and the Jacobians returned are in this convention.

    """

    def __init__(self, arm: PlanarArm, tasks: Sequence[Task], convention: str = ABSOLUTE):
        self.arm = arm
        self.tasks = tuple(tasks)
        self.convention = check_convention(convention)
        self._coordinate_map = relative_to_absolute_map(arm.num_joints)
        self.dims = tuple(t.dim for t in self.tasks)
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise ValueError(f'task names {names} have duplicates')
        #: ``<task>.<component>`` per component, levels concatenated: the layout labels of
        #: ``task_errors`` and of every per-component array.
        self.labels = tuple(f'{t.name}.{c}' for t in self.tasks for c in t.labels)

    def absolute(self, q: np.ndarray, checked: bool = False) -> np.ndarray:
        """Absolute link angles [rad] of a configuration given in this stack's convention.

        ``checked=True`` skips the shape/finiteness check for callers that already did it.
        """
        if not checked:
            q = self.arm.check_configuration(q)
        return q if self.convention == ABSOLUTE else relative_to_absolute(q)

    def values(self, q: np.ndarray) -> list:
        """Task values, one array per task."""
        q_abs = self.absolute(q)
        return [t.value(q_abs) for t in self.tasks]

    def jacobians(self, q: np.ndarray, checked: bool = False) -> list:
        """Task Jacobians w.r.t. the stack's joint coordinates, one (dim, n) array per task."""
        q_abs = self.absolute(q, checked)
        jacs = [t.jacobian(q_abs) for t in self.tasks]
        if self.convention == ABSOLUTE:
            return jacs
        # ndarray.dot: several times cheaper than @ for these small matrices (hot path).
        return [j.dot(self._coordinate_map) for j in jacs]
