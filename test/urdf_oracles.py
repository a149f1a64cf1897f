"""An independent forward kinematics of a URDF, for the tests: numpy alone, no Pinocchio.

It reads the XML itself (origin xyz/rpy, axis, type of each joint), composes the homogeneous
transforms from the root, and differentiates by central differences.  Nothing here comes from
``robotics2_ros``: it is the oracle the Pinocchio-based ``SerialArm`` is checked against.
"""

from pathlib import Path
import xml.etree.ElementTree as ElementTree

import numpy as np
from scipy.spatial.transform import Rotation

ROBOTS = Path(np.__file__).parents[1] / 'cmeel.prefix/share/example-robot-data/robots'
PANDA = ROBOTS / 'panda_description/urdf/panda.urdf'
KINOVA = ROBOTS / 'kinova_description/robots/kinova.urdf'
SO100 = ROBOTS / 'so_arm_description/urdf/so100.urdf'
UR5 = ROBOTS / 'ur_description/urdf/ur5_robot.urdf'


def _vector(text, default):
    return np.array([float(v) for v in text.split()]) if text else np.array(default, float)


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _axis_angle(axis, angle):
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


class UrdfForwardKinematics:
    """Link poses of a URDF at given positions of its movable joints (by name)."""

    def __init__(self, xml: str):
        root = ElementTree.fromstring(xml)
        self.joints = {}
        self.parent_joint = {}
        for j in root.findall('joint'):
            origin = j.find('origin')
            xyz = _vector(origin.get('xyz') if origin is not None else None, [0, 0, 0])
            rpy = _vector(origin.get('rpy') if origin is not None else None, [0, 0, 0])
            axis_el = j.find('axis')
            axis = _vector(axis_el.get('xyz') if axis_el is not None else None, [1, 0, 0])
            if not np.linalg.norm(axis) > 0:  # a fixed joint may say 0 0 0
                axis = np.array([1.0, 0.0, 0.0])
            record = dict(type=j.get('type'), parent=j.find('parent').get('link'),
                          child=j.find('child').get('link'), xyz=xyz, rot=_rpy(*rpy),
                          axis=axis / np.linalg.norm(axis))
            self.joints[j.get('name')] = record
            self.parent_joint[record['child']] = j.get('name')

    def transform(self, link: str, positions: dict) -> np.ndarray:
        """4x4 pose of ``link`` in the root frame; joints absent from ``positions`` at 0."""
        chain = []
        while link in self.parent_joint:
            name = self.parent_joint[link]
            chain.append(name)
            link = self.joints[name]['parent']
        pose = np.eye(4)
        for name in reversed(chain):
            j = self.joints[name]
            step = np.eye(4)
            step[:3, :3], step[:3, 3] = j['rot'], j['xyz']
            motion = np.eye(4)
            value = positions.get(name, 0.0)
            if j['type'] in ('revolute', 'continuous'):
                motion[:3, :3] = _axis_angle(j['axis'], value)
            elif j['type'] == 'prismatic':
                motion[:3, 3] = j['axis'] * value
            pose = pose @ step @ motion
        return pose

    def relative(self, base: str, link: str, positions: dict) -> np.ndarray:
        """4x4 pose of ``link`` in ``base``'s frame."""
        return np.linalg.inv(self.transform(base, positions)) @ self.transform(link, positions)

    def jacobian(self, base: str, link: str, joints, q, h: float = 1e-6) -> np.ndarray:
        """(6, n) by central differences: linear velocity, angular velocity, base axes."""
        jac = np.zeros((6, len(joints)))
        for i in range(len(joints)):
            plus, minus = np.array(q, float), np.array(q, float)
            plus[i] += h
            minus[i] -= h
            tp = self.relative(base, link, dict(zip(joints, plus)))
            tm = self.relative(base, link, dict(zip(joints, minus)))
            jac[:3, i] = (tp[:3, 3] - tm[:3, 3]) / (2 * h)
            # R(q+h) R(q-h)^T = exp([w] 2h): the angular velocity in base axes.
            jac[3:, i] = Rotation.from_matrix(tp[:3, :3] @ tm[:3, :3].T).as_rotvec() / (2 * h)
        return jac


def textbook_task_priority(jacobians, velocities) -> np.ndarray:
    """Siciliano-Slotine recursion with numpy.linalg.pinv, written from its definition."""
    n = jacobians[0].shape[1]
    qdot, projector = np.zeros(n), np.eye(n)
    for jac, vel in zip(jacobians, velocities):
        jp = jac @ projector
        pinv = np.linalg.pinv(jp, rcond=1e-9)
        qdot = qdot + pinv @ (vel - jac @ qdot)
        projector = projector - pinv @ jp
    return qdot


class MujocoArm:
    """A URDF loaded by MuJoCo (no Pinocchio): the dynamics oracle of the chain's joints.

    ``fusestatic`` and ``balanceinertia`` off keep every link a body with the URDF's inertia
    (then M and the bias forces equal a rigid-body recursion's on the same inertias); visuals
    and collisions are dropped (no meshes needed).  Joints of the description outside
    ``joints`` stay at 0 with zero velocity.  Gravity: MuJoCo's default (0, 0, -9.81) in the
    root frame unless ``gravity`` is given.
    """

    def __init__(self, xml: str, joints, gravity=(0.0, 0.0, -9.81)):
        import re

        import mujoco
        self.mj = mujoco
        xml = re.sub(r'<visual>.*?</visual>', '', xml, flags=re.S)
        xml = re.sub(r'<collision>.*?</collision>', '', xml, flags=re.S)
        xml = re.sub(r'(<robot[^>]*>)', r'\1<mujoco><compiler fusestatic="false" '
                     r'balanceinertia="false" discardvisual="true"/></mujoco>', xml, count=1)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.model.opt.gravity[:] = gravity
        self.data = mujoco.MjData(self.model)
        self.dofs = np.array([self.model.joint(name).dofadr[0] for name in joints])
        self.qpos = np.array([self.model.joint(name).qposadr[0] for name in joints])

    def _set(self, q, v):
        self.data.qpos[:] = 0.0
        self.data.qvel[:] = 0.0
        self.data.qpos[self.qpos] = q
        self.data.qvel[self.dofs] = v
        self.mj.mj_forward(self.model, self.data)

    def dynamics(self, q, v):
        """Return (M (n, n), bias c + g (n,)) of the chain's joints."""
        self._set(q, v)
        full = np.zeros((self.model.nv, self.model.nv))
        self.mj.mj_fullM(self.model, self.data, full)
        return full[np.ix_(self.dofs, self.dofs)], self.data.qfrc_bias[self.dofs].copy()

    def point(self, body, q, v):
        """Return (position (3,), linear Jacobian (3, n), Jdot v (3,)) of a body's origin."""
        self._set(q, v)
        bid = self.model.body(body).id
        jacp = np.zeros((3, self.model.nv))
        jdot = np.zeros((3, self.model.nv))
        self.mj.mj_jacBody(self.model, self.data, jacp, None, bid)
        self.mj.mj_jacDot(self.model, self.data, jdot, None, self.data.xpos[bid], bid)
        return (self.data.xpos[bid].copy(), jacp[:, self.dofs],
                jdot[:, self.dofs] @ np.asarray(v, float))

    def energy(self, q, v):
        """Return T + U [J]: 1/2 v^T M v and -sum m g . c over the bodies (root origin 0)."""
        mass, _ = self.dynamics(q, v)
        potential = -float(np.sum(self.model.body_mass[:, None] * self.data.xipos
                                  * self.model.opt.gravity))
        return 0.5 * float(v @ mass @ v) + potential
