"""The demo's spatial part: the same control law on real arms' URDFs (example-robot-data).

Five plant/controller pairs with ``arm_model: urdf`` run side by side under ``/urdf``:

* ``/urdf/pose``: the Panda's hand (``panda_hand_tcp``) follows a constant twist with a
  posture task below it, whose reference turns joint 1 away from the start: the posture error
  shrinks in the null space of the pose while the pose is tracked.
* ``/urdf/sns`` and ``/urdf/clamp``: the Panda's hand moves on a horizontal line, tangential
  to the circle about the base, which drives panda_joint1 into its URDF limit (2.8973 rad).
  ``sns`` holds the limit and keeps the line with the other joints; ``task_priority`` with
  ``saturation: clamp`` clips the joint alone and leaves the line.
* ``/urdf/task_priority`` and ``/urdf/robust``: the UR5's tool follows the twist J(q0) e that
  drives wrist 2 through 0, its wrist singularity.  The damped ``robust`` solve passes
  through it at moderate joint speeds; the plain solve saturates at the URDF's velocity limits
  and stalls before it.

The demo's own node (``UrdfNode``) plays the twists, stamped, at 50 Hz; the recorder keeps
the joint_states and twists, which this module grades with the core's own arm model (the one
the controllers run) into a table and a figure.  Descriptions go to the nodes as the
``robot_description`` parameter, in a params file (``write_params_file``): a URDF is too big
for ``-p``.
"""

from dataclasses import dataclass, field
import importlib.util
import json
from pathlib import Path
from typing import Dict, List, Optional

from geometry_msgs.msg import TwistStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from robotics2_ros.core.arms.serial import rotation_vector
from robotics2_ros.core.solvers.velocity_ik import pseudoinverse
from robotics2_ros.ros.urdf_model import load_chain

NS_URDF = '/urdf'
PLAY_SECONDS = 4.0               # s, how long the twists are played
RATE_HZ = 50.0                   # Hz, the twists' publishing rate
#: Hz, the plants' rate: ten plants and controllers at 100 Hz would take most of two cores.
PLANT_RATE_HZ = 50.0
#: s, the controllers' input timeout: a constant twist survives a hiccup of the demo's own
#: process on a loaded machine, instead of the arm halting for it.
INPUT_TIMEOUT = 0.5
TWIST_TOPIC = 'tool_twist'       # relative to each variant's namespace
PANDA = 'panda_description/urdf/panda.urdf'
UR5 = 'ur_description/urdf/ur5_robot.urdf'
PANDA_TIP = 'panda_hand_tcp'
UR5_TIP = 'tool0'
POSE_START = (0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785)       # rad, Panda chain order
POSE_TWIST = (0.0, 0.08, 0.0, 0.0, 0.0, 0.3)               # m/s, rad/s, base axes
POSTURE_OFFSET = 0.6             # rad, the posture reference is the start with joint 1 + this
POSTURE_GAIN = 1.0               # 1/s
LIMIT_START = (2.8, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785)      # rad, 0.097 rad below joint 1's limit
LIMIT_SPEED = 0.15               # m/s, along the tangent of the circle about the base z axis
LIMITED_JOINT = 'panda_joint1'
WRIST_START = (0.3, -1.2, 1.5, -0.8, 0.25, 0.4)            # rad, UR5 chain order
WRIST_JOINT = 4                  # wrist_2_joint, chain index: at 0 the wrist is singular
WRIST_RATE = -0.1                # rad/s, wrist 2's rate whose tool twist is played
ROBUST_THRESHOLD = 0.05          # m/rad


@dataclass(frozen=True)
class Variant:
    """One plant/controller pair of this part: arm, start, task and controller settings."""

    name: str
    robot: str                   # path under example-robot-data's robots folder
    tip: str
    start: tuple
    task: str                    # the tool task's type (pose or position)
    settings: dict = field(default_factory=dict)
    posture: bool = False        # a posture task below the tool task


VARIANTS = (
    Variant('pose', PANDA, PANDA_TIP, POSE_START, 'pose', {'method': 'task_priority'}, True),
    Variant('sns', PANDA, PANDA_TIP, LIMIT_START, 'position', {'method': 'sns'}),
    Variant('clamp', PANDA, PANDA_TIP, LIMIT_START, 'position',
            {'method': 'task_priority', 'saturation': 'clamp'}),
    Variant('task_priority', UR5, UR5_TIP, WRIST_START, 'pose', {'method': 'task_priority'}),
    Variant('robust', UR5, UR5_TIP, WRIST_START, 'pose',
            {'method': 'robust', 'robust_threshold': ROBUST_THRESHOLD}),
)
NAMES = tuple(v.name for v in VARIANTS)
LABELS = {'pose': 'task_priority', 'sns': 'sns', 'clamp': 'task_priority + clamp',
          'task_priority': 'task_priority', 'robust': f'robust ({ROBUST_THRESHOLD:g} m/rad)'}


def variant(name: str) -> Variant:
    """Return the variant called ``name``."""
    return next(v for v in VARIANTS if v.name == name)


def robots_folder() -> Path:
    """Return example-robot-data's robots folder (the cmeel wheel's share/, in site-packages).

    Raises:
        FileNotFoundError: the package example-robot-data is not installed.

    """
    spec = importlib.util.find_spec('cmeel')
    if spec is not None and spec.origin:
        folder = Path(spec.origin).parents[1] / 'cmeel.prefix/share/example-robot-data/robots'
        if folder.is_dir():
            return folder
    raise FileNotFoundError('example-robot-data is not installed (pip install '
                            'example-robot-data, see requirements.txt): run the demo with '
                            '--no-urdf to skip its URDF part')


_CHAINS: dict = {}


def description(robot: str) -> str:
    """Return the URDF text of ``robot`` (a path under the robots folder)."""
    return (robots_folder() / robot).read_text()


def chain(v: Variant):
    """Return the ``UrdfChain`` (core model, limits) of variant ``v``, cached per arm."""
    key = (v.robot, v.tip)
    if key not in _CHAINS:
        _CHAINS[key] = load_chain(description(v.robot), '', v.tip)
    return _CHAINS[key]


def tool_pose(v: Variant, q) -> tuple:
    """Return the tool's position [m] and rotation matrix in base axes at chain positions q."""
    kin = chain(v).arm.kinematics(np.asarray(q, float), [v.tip], jacobians=False)
    return kin.positions[v.tip], kin.rotations[v.tip]


def tool_jacobian(v: Variant, q) -> np.ndarray:
    """Return the tool's (6, n) frame Jacobian in base axes, linear rows first."""
    return chain(v).arm.kinematics(np.asarray(q, float), [v.tip]).jacobians[v.tip]


def limit_direction() -> np.ndarray:
    """Return the sns/clamp line's unit direction: the tangent (-p_y, p_x, 0) at the start."""
    p, _ = tool_pose(variant('sns'), LIMIT_START)
    tangent = np.array([-p[1], p[0], 0.0])
    return tangent / np.linalg.norm(tangent)


def twist(name: str) -> np.ndarray:
    """Return the constant twist (linear [m/s], angular [rad/s], base axes) of variant ``name``.

    Computed from the model at the start, once: what the demo plays and what it grades.
    """
    v = variant(name)
    if name == 'pose':
        return np.array(POSE_TWIST, float)
    if v.task == 'position':
        return np.concatenate((LIMIT_SPEED * limit_direction(), np.zeros(3)))
    rates = np.zeros(len(v.start))
    rates[WRIST_JOINT] = WRIST_RATE
    return tool_jacobian(v, v.start) @ rates


def posture_reference() -> np.ndarray:
    """Return the posture task's reference [rad]: the start with joint 1 turned."""
    reference = np.array(POSE_START, float)
    reference[0] += POSTURE_OFFSET
    return reference


def parameters(v: Variant, executable: str) -> dict:
    """Return the parameters of ``executable`` (arm_simulator or the controller) in ``v``."""
    common = {'arm_model': 'urdf', 'robot_description': description(v.robot),
              'tip_link': v.tip}
    if executable == 'arm_simulator':
        return {**common, 'initial_positions': [float(x) for x in v.start],
                'rate_hz': PLANT_RATE_HZ, 'command_timeout': INPUT_TIMEOUT}
    tasks = {'tool': {'type': v.task, 'link': v.tip, 'desired_topic': TWIST_TOPIC}}
    if v.posture:
        tasks['rest'] = {'type': 'posture',
                         'reference_positions': [float(x) for x in posture_reference()],
                         'gain': POSTURE_GAIN}
    return {**common, 'tasks': list(tasks), **tasks, **v.settings,
            'command_timeout': INPUT_TIMEOUT}


def namespace(name: str) -> str:
    """Return the namespace of variant ``name``."""
    return f'{NS_URDF}/{name}'


def processes() -> List[tuple]:
    """Return (executable, namespace, parameters) of every process of this part."""
    return [(exe, namespace(v.name), parameters(v, exe)) for v in VARIANTS
            for exe in ('arm_simulator', 'task_priority_controller')]


def joint_states_topic(name: str) -> str:
    """Return the joint_states topic of variant ``name`` (recorded by the demo's bag)."""
    return f'{namespace(name)}/joint_states'


def twist_topic(name: str) -> str:
    """Return the desired-twist topic of variant ``name`` (played here, recorded)."""
    return f'{namespace(name)}/{TWIST_TOPIC}'


def recorded_topics() -> List[str]:
    """Topics of this part the bag must hold."""
    return [t for name in NAMES for t in (joint_states_topic(name), twist_topic(name))]


def _yaml_value(value, indent: int) -> str:
    if isinstance(value, dict):
        pad = ' ' * indent
        return '\n' + '\n'.join(f'{pad}{k}:{_yaml_value(v, indent + 2)}'
                                for k, v in value.items())
    if isinstance(value, str) and '\n' in value:
        # A block scalar carries the XML as it is: no quoting, no escapes.
        pad = ' ' * indent
        return ' |\n' + '\n'.join(pad + line if line.strip() else ''
                                  for line in value.splitlines())
    return ' ' + json.dumps(value)  # JSON scalars and lists are YAML flow values


def write_params_file(params: dict, path: Path) -> Path:
    """Write ``params`` (dotted or nested names) as a ``/**`` ROS params file at ``path``."""
    tree: dict = {}
    for key, value in params.items():
        node = tree
        *parents, leaf = key.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('/**:\n  ros__parameters:' + _yaml_value(tree, 4) + '\n')
    return path


class UrdfNode(Node):
    """Plays every variant's twist into its namespace (the recorder keeps states and twists)."""

    def __init__(self, rate_hz: float = RATE_HZ):
        super().__init__('demo_urdf')
        self.playing = False
        self.stop_ticks = 0      # zero twists still to send after the play
        self.twists = {name: twist(name) for name in NAMES}
        self.pubs = {name: self.create_publisher(TwistStamped, twist_topic(name), 10)
                     for name in NAMES}
        # A posture moves the arm as soon as its controller runs: each plant is reset to its
        # start just before the play, so the posture error starts where the table says.
        self.reset_clients = [self.create_client(Trigger, f'{namespace(name)}/arm_simulator/'
                                                 'reset') for name in NAMES]
        # Receipt time [s, monotonic] of each plant's last joint_states: the play starts once
        # every plant has published its state after the reset, so the bag's last state before
        # the first twist is the start (a reset answered but not yet published left the
        # state before it there, 0.26 rad of posture motion, in CI).
        self.state_times = {name: -float('inf') for name in NAMES}
        for name in NAMES:
            self.create_subscription(JointState, joint_states_topic(name),
                                     lambda _msg, n=name: self._on_state(n), 10)
        self.create_timer(1.0 / rate_hz, self._tick)

    def _on_state(self, name):
        import time
        self.state_times[name] = time.monotonic()

    def published_since(self, moment: float) -> bool:
        """Tell whether every plant has published joint_states after ``moment`` (monotonic)."""
        return all(t > moment for t in self.state_times.values())

    def ready(self) -> bool:
        """Tell whether every controller subscribes to its twist (and not the recorder alone)."""
        return all(any(i.node_name == 'task_priority_controller'
                       for i in self.get_subscriptions_info_by_topic(twist_topic(name)))
                   for name in NAMES)

    def stop(self, ticks: int = 5):
        """End the play with ``ticks`` zero twists (the controllers hold a twist for 0.5 s)."""
        self.playing = False
        self.stop_ticks = ticks

    def _tick(self):
        if not self.playing and self.stop_ticks <= 0:
            return
        stopping = not self.playing
        self.stop_ticks -= stopping
        stamp = self.get_clock().now().to_msg()
        for name, pub in self.pubs.items():
            msg = TwistStamped()
            msg.header.stamp = stamp
            values = np.zeros(6) if stopping else self.twists[name]
            (msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z) = values[:3]
            (msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z) = values[3:]
            pub.publish(msg)


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


@dataclass
class Recorded:
    """One variant's recorded samples: joint_states in chain order and the twist's play times."""

    t: np.ndarray                # s, joint_states header stamps
    q: np.ndarray                # (k, n) rad, chain order
    qdot: np.ndarray             # (k, n) rad/s, the command the plant applied
    twists: np.ndarray           # (m, 7): header stamp [s], then the twist as played
    play: Optional[tuple]        # (first, last) stamp of a non-zero twist [s], or None


def samples_from_bag(messages) -> Dict[str, Recorded]:
    """Per variant, its ``Recorded`` samples from ``read_bag``'s (topic, type, t_ns, msg)."""
    states = {joint_states_topic(name): name for name in NAMES}
    twists = {twist_topic(name): name for name in NAMES}
    rows: Dict[str, list] = {name: [] for name in NAMES}
    stamps: Dict[str, list] = {name: [] for name in NAMES}
    for topic, _, _, msg in messages:
        if topic in states:
            name = states[topic]
            joints = chain(variant(name)).joint_names
            index = {n: i for i, n in enumerate(msg.name)}
            if all(j in index for j in joints):
                velocity = list(msg.velocity) or [0.0] * len(msg.name)
                rows[name].append((_stamp(msg), [msg.position[index[j]] for j in joints],
                                   [velocity[index[j]] for j in joints]))
        elif topic in twists:
            lin, ang = msg.twist.linear, msg.twist.angular
            stamps[twists[topic]].append((_stamp(msg), lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))
    out = {}
    for name in NAMES:
        data = sorted(rows[name], key=lambda r: r[0])
        n = len(variant(name).start)
        played = np.array(sorted(stamps[name])).reshape(-1, 7)
        moving = played[np.abs(played[:, 1:]).max(axis=1) > 0, 0]
        out[name] = Recorded(np.array([r[0] for r in data]),
                             np.array([r[1] for r in data]).reshape(-1, n),
                             np.array([r[2] for r in data]).reshape(-1, n), played,
                             (moving.min(), moving.max()) if moving.size else None)
    return out


def _rotation(axis_angle: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    angle = float(np.linalg.norm(axis_angle))
    if angle < 1e-12:
        return np.eye(3)
    k = np.asarray(axis_angle) / angle
    skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew


def integrated_twist(twists: np.ndarray, times: np.ndarray) -> tuple:
    """Integrate the recorded twists, each held from its stamp to the next, up to ``times``.

    Returns the displacement [m] (k, 3) and the rotations (k, 3, 3) at each time, in base
    axes (an angular velocity in base axes turns R into exp([w] dt) R).
    """
    displacement, rotations = [], []
    stamps, values = twists[:, 0], twists[:, 1:]
    ends = np.append(stamps[1:], np.inf)
    for t in times:
        held = np.clip(np.minimum(ends, t) - stamps, 0.0, None)
        displacement.append(held @ values[:, :3])
        rotation = np.eye(3)
        for dt, w in zip(held, values[:, 3:]):
            if dt > 0:
                rotation = _rotation(w * dt) @ rotation
        rotations.append(rotation)
    return np.array(displacement).reshape(-1, 3), np.array(rotations).reshape(-1, 3, 3)


def tracking(name: str, rec: Recorded) -> dict:
    """Tool pose against the integrated recorded twists, from the first twist played on.

    Returns arrays ``t`` [s, from the first non-zero twist], ``position_error`` [m] and
    ``orientation_error`` [rad, angle of R R_expected^T]; the start pose is the last state
    before the first twist.
    """
    v = variant(name)
    if rec.play is None or len(rec.t) < 2:
        return {'t': np.zeros(0), 'position_error': np.zeros(0),
                'orientation_error': np.zeros(0)}
    first = rec.play[0]
    before = np.flatnonzero(rec.t <= first)
    p0, r0 = tool_pose(v, rec.q[before[-1] if before.size else 0])
    keep = _graded(rec) & (rec.t >= first)
    displacement, rotations = integrated_twist(rec.twists, rec.t[keep])
    t = rec.t[keep] - first
    position_error, orientation_error = [], []
    for q, dp, dr in zip(rec.q[keep], displacement, rotations):
        p, r = tool_pose(v, q)
        position_error.append(np.linalg.norm(p - p0 - dp))
        orientation_error.append(np.linalg.norm(rotation_vector(r @ (dr @ r0).T)))
    return {'t': t, 'position_error': np.array(position_error),
            'orientation_error': np.array(orientation_error)}


#: s, how long after the last twist a sample is still graded (the arm has stopped by then).
SETTLE = 0.3


def _played(rec: Recorded) -> np.ndarray:
    """Mask of the samples from the last one before the first twist on."""
    if rec.play is None:
        return np.zeros(len(rec.t), bool)
    before = np.flatnonzero(rec.t <= rec.play[0])
    return np.arange(len(rec.t)) >= (before[-1] if before.size else 0)


def _graded(rec: Recorded) -> np.ndarray:
    """Mask of the played samples up to ``SETTLE`` after the last twist."""
    if rec.play is None:
        return np.zeros(len(rec.t), bool)
    return _played(rec) & (rec.t <= rec.play[1] + SETTLE)


def pose_alone(rec: Recorded) -> np.ndarray:
    """Return where the pose task alone would leave the Panda: q [rad] at the play's end.

    The same twist from the same recorded start, J^+ v integrated with the core's model at
    the plants' rate: what the posture task changes, in the null space of the pose.
    """
    v = variant('pose')
    q = rec.q[_played(rec)][0].copy()
    values = twist('pose')
    steps = int(round((rec.play[1] - rec.play[0] + 1.0 / RATE_HZ) * PLANT_RATE_HZ))
    for _ in range(steps):
        q = q + pseudoinverse(tool_jacobian(v, q))[0] @ values / PLANT_RATE_HZ
    return q


def analyse(samples: Dict[str, Recorded]) -> dict:
    """Return the figures of merit of every variant (JSON-friendly floats), by variant name."""
    nan = float('nan')
    out = {}
    for name, rec in samples.items():
        v = variant(name)
        result = {'samples': int(len(rec.t))}
        mask = _graded(rec)
        if mask.sum() < 2:
            out[name] = result
            continue
        q, qdot = rec.q[mask], rec.qdot[mask]
        track = tracking(name, rec)
        for key in ('position_error', 'orientation_error'):
            values = track[key]
            result[f'max_{key}'] = float(values.max()) if values.size else nan
        result['max_joint_speed'] = float(np.abs(qdot).max())
        if v.posture:
            reference = posture_reference()
            result['posture_error_start'] = float(np.linalg.norm(q[0] - reference))
            result['posture_error_end'] = float(np.linalg.norm(q[-1] - reference))
            result['joint1_end'] = float(q[-1, 0])
            alone = pose_alone(rec)
            result['pose_alone_posture_error_end'] = float(np.linalg.norm(alone - reference))
            result['pose_alone_joint1_end'] = float(alone[0])
        if v.task == 'position':
            limit = chain(v).limits[0].max_position
            direction = limit_direction()
            tip = np.array([tool_pose(v, x)[0] for x in q])
            rel = tip - tip[0]
            off = rel - np.outer(rel @ direction, direction)
            dt = np.diff(rec.t[mask], prepend=rec.t[mask][0])
            result.update(limit=float(limit), max_position=float(q[:, 0].max()),
                          overshoot=float(max(0.0, q[:, 0].max() - limit)),
                          at_limit_s=float(dt[q[:, 0] > limit - 1e-3].sum()),
                          travel=float(rel[-1] @ direction),
                          off_path=float(np.linalg.norm(off, axis=1).max()))
        if v.robot == UR5:
            sigma = [np.linalg.svd(tool_jacobian(v, x), compute_uv=False).min() for x in q]
            result.update(min_sigma=float(min(sigma)), wrist_end=float(q[-1, WRIST_JOINT]),
                          wrist_min=float(q[:, WRIST_JOINT].min()))
        out[name] = result
    return out


def _f(results, name, key, spec):
    value = results.get(name, {}).get(key)
    return '-' if value is None else format(value, spec)


def _list(values, digits: int = 3) -> str:
    return '[' + ', '.join(f'{round(float(x), digits):g}' for x in values) + ']'


def table(results: dict) -> str:
    """Markdown tables of the three segments."""
    p = twist('pose')
    s = twist('sns')
    w = twist('robust')
    lines = [
        f'URDF arms (example-robot-data), {PLAY_SECONDS:g} s each, played side by side:', '',
        f'Pose with a posture below it (Panda, {PANDA_TIP}; twist lin {_list(p[:3])} m/s, ang '
        f'{_list(p[3:])} rad/s, base axes; posture: start with joint 1 + {POSTURE_OFFSET:g} '
        f'rad, gain {POSTURE_GAIN:g})', '',
        '| controller | position error [m] | orientation error [rad] | posture error at start '
        f'[rad] | posture error at end [rad] | {LIMITED_JOINT} at the end (reference '
        f'{posture_reference()[0]:g}) [rad] |', '|---|---|---|---|---|---|',
        f'| {LABELS["pose"]} + posture | {_f(results, "pose", "max_position_error", ".2e")} | '
        f'{_f(results, "pose", "max_orientation_error", ".2e")} | '
        f'{_f(results, "pose", "posture_error_start", ".3f")} | '
        f'{_f(results, "pose", "posture_error_end", ".3f")} | '
        f'{_f(results, "pose", "joint1_end", ".3f")} |',
        f'| pose alone (the core, offline, same start and twist) | - | - | '
        f'{_f(results, "pose", "posture_error_start", ".3f")} | '
        f'{_f(results, "pose", "pose_alone_posture_error_end", ".3f")} | '
        f'{_f(results, "pose", "pose_alone_joint1_end", ".3f")} |', '',
        f'Joint limit on the Panda: {LIMITED_JOINT} <= '
        f'{_f(results, "sns", "limit", ".4f")} rad (URDF), {PANDA_TIP} at '
        f'{np.linalg.norm(s[:3]):g} m/s along {_list(limit_direction(), 3)} (base axes)',
        '', f'| controller | max {LIMITED_JOINT} [rad] | past the limit [rad] | at the limit [s] '
        '| travel along v [m] | off the path [m] |', '|---|---|---|---|---|---|']
    for name in ('sns', 'clamp'):
        lines.append(f'| {LABELS[name]} | {_f(results, name, "max_position", ".4f")} | '
                     f'{_f(results, name, "overshoot", ".1e")} | '
                     f'{_f(results, name, "at_limit_s", ".2f")} | '
                     f'{_f(results, name, "travel", ".3f")} | '
                     f'{_f(results, name, "off_path", ".4f")} |')
    lines += ['', f'Wrist singularity of the UR5 ({UR5_TIP}, pose task; twist J(q0) e, e = '
              f'{WRIST_RATE:g} rad/s on wrist 2 from {WRIST_START[WRIST_JOINT]:g} rad: lin '
              f'{_list(w[:3], 4)} m/s, ang {_list(w[3:], 4)} rad/s)', '',
              '| controller | min sigma(J) [m/rad] | max joint speed [rad/s] | position error '
              '[m] | wrist 2 at the end [rad] |', '|---|---|---|---|---|']
    for name in ('task_priority', 'robust'):
        lines.append(f'| {LABELS[name]} | {_f(results, name, "min_sigma", ".4f")} | '
                     f'{_f(results, name, "max_joint_speed", ".2f")} | '
                     f'{_f(results, name, "max_position_error", ".2e")} | '
                     f'{_f(results, name, "wrist_end", ".3f")} |')
    return '\n'.join(lines)


def plot(samples: Dict[str, Recorded], path) -> None:
    """Draw the three segments into ``path``: 2 x 3 panels (pose, limit, singularity)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(15, 8.5))
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(2, 3, k) for k in range(1, 7)]
    colours = {'pose': 'tab:green', 'sns': 'tab:blue', 'clamp': 'tab:red',
               'task_priority': 'tab:red', 'robust': 'tab:blue'}

    def window(name):
        rec = samples[name]
        mask = _played(rec)
        t0 = rec.play[0] if rec.play else (rec.t[0] if len(rec.t) else 0.0)
        return rec, mask, rec.t[mask] - t0

    rec, mask, t = window('pose')
    track = tracking('pose', rec)
    if track['t'].size:
        axes[0].plot(track['t'], track['position_error'] * 1e3, label='position [mm]')
        axes[0].plot(track['t'], track['orientation_error'] * 1e3, label='orientation [mrad]')
    axes[0].set_title(f'Panda pose: {PANDA_TIP} against the integrated twist')
    axes[0].set_xlabel('time [s]')
    axes[0].set_ylabel('tracking error')
    axes[0].legend(loc='best')
    if mask.sum():
        axes[1].plot(t, np.linalg.norm(rec.q[mask] - posture_reference(), axis=1),
                     color=colours['pose'], label='|q - q_ref|')
        axes[1].plot(t, rec.q[mask][:, 0], color='k', linestyle=':', label='panda_joint1 [rad]')
    axes[1].set_title('posture in the null space of the pose')
    axes[1].set_xlabel('time [s]')
    axes[1].set_ylabel('[rad]')
    axes[1].legend(loc='best')

    limit = chain(variant('sns')).limits[0].max_position
    direction = limit_direction()
    start, _ = tool_pose(variant('sns'), LIMIT_START)
    for name in ('sns', 'clamp'):
        rec, mask, t = window(name)
        if mask.sum() < 2:
            continue
        axes[2].plot(t, rec.q[mask][:, 0], color=colours[name], label=LABELS[name])
        tip = np.array([tool_pose(variant(name), x)[0] for x in rec.q[mask]])
        axes[3].plot(tip[:, 0], tip[:, 1], color=colours[name], label=LABELS[name])
    axes[2].axhline(limit, color='k', linestyle='--', label=f'URDF limit {limit:g} rad')
    axes[2].set_title(f'Panda: {LIMITED_JOINT} against its limit')
    axes[2].set_xlabel('time [s]')
    axes[2].set_ylabel(f'{LIMITED_JOINT} [rad]')
    axes[2].legend(loc='lower right')
    reach = start + direction * LIMIT_SPEED * PLAY_SECONDS
    axes[3].plot([start[0], reach[0]], [start[1], reach[1]], color='k', linestyle=':',
                 label='commanded path')
    axes[3].set_aspect('equal', adjustable='datalim')
    axes[3].set_title(f'{PANDA_TIP} path, top view')
    axes[3].set_xlabel('x [m]')
    axes[3].set_ylabel('y [m]')
    axes[3].legend(loc='best')

    for name in ('task_priority', 'robust'):
        rec, mask, t = window(name)
        if mask.sum() < 2:
            continue
        axes[4].plot(t, rec.q[mask][:, WRIST_JOINT], color=colours[name], label=LABELS[name])
        axes[5].plot(t, np.abs(rec.qdot[mask]).max(axis=1), color=colours[name],
                     label=LABELS[name])
    axes[4].axhline(0.0, color='k', linestyle='--', label='singular (wrist 2 = 0)')
    axes[4].set_title('UR5: wrist 2 through its singularity')
    axes[4].set_xlabel('time [s]')
    axes[4].set_ylabel('wrist_2_joint [rad]')
    axes[4].legend(loc='best')
    axes[5].set_title('UR5: largest joint speed')
    axes[5].set_xlabel('time [s]')
    axes[5].set_ylabel('max |qdot| [rad/s]')
    axes[5].legend(loc='best')
    fig.tight_layout()
    fig.savefig(str(path), dpi=100)

