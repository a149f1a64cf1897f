"""The frame rule of a URDF arm's spatial inputs: which header.frame_id a node accepts, and how.

A reference pose (kinematics_node) or a twist (the controller) names its frame in
``header.frame_id``:

* empty or ``base_link``: it is in base_link axes already;
* another link of the chain: it is in that link's frame, taken at the current state (the
  link's pose from ``SerialArm.kinematics``, base axes);
* anything else is refused (``InputError`` naming the frame and the accepted ones): the node
  has no transform for it, and guessing one would move the arm somewhere else.
"""

from typing import Optional, Sequence

import numpy as np

from robotics2_ros.ros.conversions import InputError, read_finite


class LinkFrames:
    """The accepted frames of a chain: base_link and its links.

    Args:
        base_link: the chain's base (whose axes the answers are in).
        links: the links of the chain, base to tip.

    """

    def __init__(self, base_link: str, links: Sequence[str]):
        self.base_link = base_link
        self.links = tuple(links)
        self._links = set(self.links)

    def link_of(self, frame_id: str) -> Optional[str]:
        """Return the chain link ``frame_id`` names, None for base axes (InputError if unknown)."""
        if frame_id in ('', self.base_link):
            return None
        if frame_id not in self._links:
            raise InputError(f'frame_id {frame_id!r} is neither base_link {self.base_link!r} '
                             f'nor a link of the chain ({", ".join(self.links)})')
        return frame_id


def read_pose(pose, what: str) -> tuple:
    """Return (position [m] (3,), rotation (3, 3)) of a geometry_msgs/Pose, or raise InputError.

    The quaternion is normalised; a zero or non-finite one is refused (it is no rotation).
    """
    p, o = pose.position, pose.orientation
    position = read_finite((p.x, p.y, p.z), f'{what} position')
    quat = read_finite((o.x, o.y, o.z, o.w), f'{what} orientation')
    # Scaled first: the norm of (0, 0, 1e200, 1e200) would overflow to inf.
    largest = float(np.abs(quat).max())
    quat = quat / largest if largest > 0.0 else quat
    norm = float(np.linalg.norm(quat))
    if norm < 1e-9:
        raise InputError(f'{what} orientation is the zero quaternion')
    x, y, z, w = quat / norm
    rotation = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return position, rotation


def pose_in_base(link_position: np.ndarray, link_rotation: np.ndarray, position: np.ndarray,
                 rotation: np.ndarray) -> tuple:
    """Return a pose given in a link's frame in base axes, from the link's pose (base axes)."""
    return link_position + link_rotation @ position, link_rotation @ rotation
