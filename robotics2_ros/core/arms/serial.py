"""Any serial arm, on a Pinocchio model of its chain: link poses and Jacobians in base axes.

``SerialArm`` holds a Pinocchio model whose joints are exactly the controlled ones, base to tip
(``robotics2_ros.ros.urdf_model`` builds it from a URDF and locks every other joint).  It
answers, for joint positions q (one value per joint: rad for revolute and continuous joints,
m for prismatic ones), every link's pose and frame Jacobian relative to ``base_link``:

* positions in m, rotations as matrices, both in base_link axes;
* Jacobians (6, n): rows 0-2 the linear velocity [m/s] of the link's origin, rows 3-5 its
  angular velocity [rad/s], both in base_link axes (Pinocchio's LOCAL_WORLD_ALIGNED, rotated
  into the base: the base does not move with the controlled joints).

Continuous joints carry unwrapped angles here; Pinocchio represents them by (cos, sin), so
``pinocchio_configuration`` converts.  Pinocchio is the engine; the tests check it against a
numpy forward kinematics of the parsed URDF, never against itself.
"""

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pinocchio as pin

from robotics2_ros.core.arms.configuration import checked_configuration


#: Pinocchio's frame Jacobians at the frame's origin in the world's axes (the base's, up to
#: its constant rotation: ``SerialArm._base_rotation6``).
_IN_WORLD_AXES = pin.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class LinkKinematics:
    """One state's answers: pose and Jacobian of each link asked for, relative to the base.

    Attributes:
        positions: link name -> origin position [m], shape (3,), base axes.
        rotations: link name -> rotation matrix (3, 3) of the link in base axes.
        jacobians: link name -> Jacobian (6, n) [m/rad or m/m; rad/rad], linear rows first.

    """

    positions: dict
    rotations: dict
    jacobians: dict


class SerialArm:
    """A serial chain of n movable joints on a Pinocchio model (see the module docstring).

    Args:
        model: a Pinocchio model with exactly the chain's joints, base to tip (nv = n).
        base_link: the link whose frame the answers are expressed in.
        links: the links of the chain, base to tip (the task links must be among them).

    Raises:
        ValueError: a link that is not a BODY frame of the model, or a joint that is not
            one degree of freedom.

    """

    def __init__(self, model, base_link: str, links: Sequence[str]):
        self.model = model
        self.data = model.createData()
        self.base_link = base_link
        self.links = tuple(links)
        self.joint_names = tuple(model.names[i] for i in range(1, model.njoints))
        joints = [model.joints[i] for i in range(1, model.njoints)]
        if model.nv != len(joints) or any(j.nv != 1 for j in joints):
            raise ValueError('every controlled joint must have one degree of freedom')
        #: True for a continuous (unbounded revolute) joint: two coordinates (cos, sin).
        self.continuous = np.array([j.nq == 2 for j in joints])
        idx = np.array([j.idx_q for j in joints])
        self._plain_q = idx[~self.continuous]
        self._cos_q = idx[self.continuous]
        # Pinocchio's configuration is q itself when every joint is one coordinate, in order.
        self._q_is_config = bool(not self.continuous.any()
                                 and np.array_equal(idx, np.arange(len(joints))))
        self._frames = {}
        self._frame_lists = {}  # a tuple of links -> their frame ids (link_jacobians)
        for link in (base_link,) + self.links:
            if not model.existFrame(link, pin.BODY):
                raise ValueError(f'link {link!r} is not a link of the model')
            # BODY: a URDF may name a link and a joint alike, and both become frames.
            self._frames[link] = model.getFrameId(link, pin.BODY)
        # A base on the universe joint (what load_chain builds: every joint above it locked)
        # has a constant placement, so Jacobians need no forward kinematics of the base:
        # (6, 6) blockdiag(R^T, R^T) rotates them into base axes (None: R is the identity).
        base_frame = model.frames[self._frames[base_link]]
        self._fixed_base = base_frame.parentJoint == 0
        rotation_t = np.asarray(base_frame.placement.rotation).T
        self._base_rotation6 = None
        if self._fixed_base and not np.array_equal(rotation_t, np.eye(3)):
            self._base_rotation6 = np.zeros((6, 6))
            self._base_rotation6[:3, :3] = self._base_rotation6[3:, 3:] = rotation_t

    @property
    def num_joints(self) -> int:
        """Number of controlled joints n."""
        return self.model.nv

    def check_configuration(self, q: Sequence[float]) -> np.ndarray:
        """Return q as a float array of shape (n,), or raise ValueError if wrong or non-finite."""
        return checked_configuration(q, self.num_joints)

    def pinocchio_configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration vector (nq,) for joint positions q (n,).

        Where every joint is one coordinate, in order, that is q itself (not a copy).
        """
        if self._q_is_config:
            return q
        config = np.empty(self.model.nq)
        config[self._plain_q] = q[~self.continuous]
        angles = q[self.continuous]
        config[self._cos_q] = np.cos(angles)
        config[self._cos_q + 1] = np.sin(angles)
        return config

    def kinematics(self, q: np.ndarray, links: Sequence[str], checked: bool = False,
                   jacobians: bool = True) -> LinkKinematics:
        """Poses (and, with ``jacobians``, Jacobians) of ``links`` at q, relative to the base.

        Raises:
            ValueError: q of the wrong shape or not finite (unless ``checked``), or a link
                that is not on the chain.

        """
        if not checked:
            q = self.check_configuration(q)
        model, data = self.model, self.data
        config = self.pinocchio_configuration(q)
        if jacobians:
            pin.computeJointJacobians(model, data, config)  # forward kinematics included
        else:
            pin.forwardKinematics(model, data, config)
        pin.updateFramePlacements(model, data)
        base = data.oMf[self._frames[self.base_link]]
        base_rotation_t = base.rotation.T
        base_translation = base.translation
        positions, rotations, jacs = {}, {}, {}
        for link in links:
            frame = self._frames.get(link)
            if frame is None:
                raise ValueError(f'link {link!r} is not on the chain {list(self.links)}')
            placement = data.oMf[frame]
            positions[link] = base_rotation_t @ (placement.translation - base_translation)
            rotations[link] = base_rotation_t @ placement.rotation
            if jacobians:
                jac = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
                jacs[link] = np.vstack((base_rotation_t @ jac[:3], base_rotation_t @ jac[3:]))
        return LinkKinematics(positions, rotations, jacs)

    def link_jacobians(self, q: np.ndarray, links: Sequence[str],
                       checked: bool = False) -> list:
        """Jacobians (6, n) of ``links`` at q, in base axes (as ``kinematics``), nothing else.

        The control loop's call: one ``computeFrameJacobian`` for one link, else one
        ``computeJointJacobians`` and one ``getFrameJacobian`` per link (which places that
        frame itself); none of the poses of ``kinematics``.

        Raises:
            ValueError: as ``kinematics``.

        """
        if not self._fixed_base:  # a base that moves with the joints: the general path
            kin = self.kinematics(q, links, checked)
            return [kin.jacobians[link] for link in links]
        frames = self._frame_lists.get(links)
        if frames is None:
            frames = tuple(self._frames.get(link) for link in links)
            if None in frames:
                link = links[frames.index(None)]
                raise ValueError(f'link {link!r} is not on the chain {list(self.links)}')
            if isinstance(links, tuple):  # a stack asks with the same tuple at every step
                self._frame_lists[links] = frames
        if not checked:
            q = checked_configuration(q, self.model.nv)
        model, data = self.model, self.data
        config = q if self._q_is_config else self.pinocchio_configuration(q)
        if len(frames) == 1:  # forward kinematics and that one frame's Jacobian, one call
            jacs = [pin.computeFrameJacobian(model, data, config, frames[0], _IN_WORLD_AXES)]
        else:
            pin.computeJointJacobians(model, data, config)
            jacs = [pin.getFrameJacobian(model, data, frame, _IN_WORLD_AXES) for frame in frames]
        rotate = self._base_rotation6
        return jacs if rotate is None else [rotate.dot(jac) for jac in jacs]


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] (axis times angle, angle in [0, pi]) of a rotation matrix."""
    return np.asarray(pin.log3(np.asarray(rotation, dtype=float)))
