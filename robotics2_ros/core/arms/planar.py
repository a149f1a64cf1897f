"""Planar serial arm of revolute joints: geometry, forward kinematics, joint conventions.

Frames: everything lives in the base frame (x0, y0) of the plane; lengths in metres, angles
in radians.

Joint conventions:

* ``absolute`` (the exercise's): q_i is the angle of link i measured from the x0 axis.
* ``relative`` (Denavit-Hartenberg): theta_1 = q_1, theta_i = q_i - q_{i-1} for i >= 2, i.e.
  what the encoders of a real arm (or a URDF robot) report.

The two are related by q = T theta with T the lower-triangular matrix of ones, so a Jacobian
with respect to theta is J_theta = J_q T.  Minimum-norm solutions differ between the two
(they minimise different norms), which is why the convention is a choice, not a detail.
"""

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from robotics2_ros.core.arms.configuration import checked_configuration

ABSOLUTE = 'absolute'
RELATIVE = 'relative'
CONVENTIONS = (ABSOLUTE, RELATIVE)


def check_convention(convention: str) -> str:
    """Return ``convention`` if it is known, else raise ValueError naming the accepted ones."""
    if convention not in CONVENTIONS:
        raise ValueError(
            f'joint convention {convention!r} is not one of {", ".join(CONVENTIONS)}')
    return convention


def relative_to_absolute(theta: np.ndarray) -> np.ndarray:
    """Absolute link angles q [rad] from relative (DH) joint angles theta [rad]."""
    return np.cumsum(np.asarray(theta, dtype=float), axis=-1)


def absolute_to_relative(q: np.ndarray) -> np.ndarray:
    """Relative (DH) joint angles theta [rad] from absolute link angles q [rad]."""
    q = np.asarray(q, dtype=float)
    theta = q.copy()
    theta[..., 1:] = np.diff(q, axis=-1)
    return theta


def relative_to_absolute_map(n: int) -> np.ndarray:
    """Matrix T (n, n) with q = T theta and qdot = T thetadot (lower-triangular ones)."""
    return np.tril(np.ones((n, n)))


@dataclass(frozen=True)
class PlanarArm:
    """Geometry of an n-link planar arm with revolute joints, base at the origin of (x0, y0).

    Attributes:
        link_lengths: length of each link [m], all positive and finite.

    Example:
        >>> arm = PlanarArm()             # the exercise's arm: three links of 1 m
        >>> arm.link_tip_positions([0.0, 0.0, 0.0])[-1]
        array([3., 0.])

    """

    link_lengths: tuple = (1.0, 1.0, 1.0)

    def __post_init__(self):
        lengths = tuple(float(v) for v in self.link_lengths)
        if len(lengths) < 1:
            raise ValueError('link_lengths must hold at least one length')
        for i, length in enumerate(lengths):
            if not np.isfinite(length) or length <= 0.0:
                raise ValueError(
                    f'link_lengths[{i}] = {length!r} must be a finite length > 0 m')
        object.__setattr__(self, 'link_lengths', lengths)
        object.__setattr__(self, '_lengths', np.array(lengths))

    @property
    def num_joints(self) -> int:
        """Number of joints (= links) n."""
        return len(self.link_lengths)

    def check_configuration(self, q: Sequence[float]) -> np.ndarray:
        """Return q as a float array of shape (n,), or raise ValueError if wrong or non-finite."""
        return checked_configuration(q, self.num_joints)

    def link_tip_positions(self, q: Sequence[float]) -> np.ndarray:
        """Positions of the tips of links 1..n in the base frame [m], shape (n, 2).

        Args:
            q: absolute link angles [rad], shape (n,).

        """
        q = np.asarray(q, dtype=float)
        steps = self._lengths[:, None] * np.stack((np.cos(q), np.sin(q)), axis=-1)
        return np.cumsum(steps, axis=0)

    def link_tip_jacobian(self, q: Sequence[float], link: int) -> np.ndarray:
        """Jacobian (2, n) of the tip of ``link`` (1-based) w.r.t. absolute angles [m/rad].

        Column i is l_i (-sin q_i, cos q_i) for i <= link and zero beyond: with absolute
        angles, link i's tip moves only with the links up to it.
        """
        q = np.asarray(q, dtype=float)
        jac = np.zeros((2, self.num_joints))
        lengths = self._lengths[:link]
        jac[0, :link] = -lengths * np.sin(q[:link])
        jac[1, :link] = lengths * np.cos(q[:link])
        return jac

    def joint_positions(self, q: Sequence[float]) -> np.ndarray:
        """Return base and link-tip positions [m], shape (n + 1, 2): the polyline of the arm."""
        return np.vstack((np.zeros((1, 2)), self.link_tip_positions(q)))
