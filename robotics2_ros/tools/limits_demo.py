"""The demo's joint-limit part: SNS keeps the end effector on its path where clamping leaves it.

Two copies of the 3R plant and controller, in ``/limits/sns`` and ``/limits/clamp``, get the
same desired end-effector velocity, with the same hard position limit on ``joint2`` (a real
limit: relative joint angle, as joint_states carry it).  The velocity drives joint2 into its
limit within a second.  ``method: sns`` saturates joint2 at the limit and moves the other joints
in its null space, giving up the lower-priority height task; ``task_priority`` with
``saturation: clamp`` (what a joint-level limiter does) clips joint2 alone, and the end effector
leaves its path.  The demo's own node plays the velocity; the demo's recorder keeps both arms'
joint_states, which this module turns into a table and a figure with the limit lines.
"""

from dataclasses import dataclass
from typing import Dict, List, Sequence

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from robotics2_ros.core.arms.planar import PlanarArm, relative_to_absolute

NS_LIMITS = '/limits'
LIMITED_JOINT = 'joint2'
LIMIT = 0.9                      # rad, upper position limit of joint2 (relative angle)
LOWER = -2.5                     # rad
VELOCITY = (-0.15, 0.05)         # m/s, the desired end-effector velocity
START = (0.2, 0.7, -1.5)         # rad, relative joint angles
LINK_LENGTHS = (1.0, 1.0, 1.0)   # m, the default arm
PLAY_SECONDS = 4.0               # s, how long the velocity is played at least
#: s, how long it is played at most: beyond PLAY_SECONDS while an arm has not yet been at the
#: limit for AT_LIMIT_SECONDS (a loaded machine starves the loops and the arms get there late).
PLAY_MAX_SECONDS = 12.0
AT_LIMIT_SECONDS = 1.0
#: rad, a joint2 above the limit less this is at it (for the table's ``at_limit_s`` too).
AT_LIMIT_TOLERANCE = 1e-3
#: The two controllers compared: name -> parameters beyond the joint limit.
VARIANTS = {
    'sns': {'method': 'sns'},
    'clamp': {'method': 'task_priority', 'saturation': 'clamp'},
}


def limit_parameters() -> dict:
    """Return the joint_limits parameters of the limited joint (ros2_control's names)."""
    prefix = f'joint_limits.{LIMITED_JOINT}'
    return {f'{prefix}.has_position_limits': True, f'{prefix}.min_position': LOWER,
            f'{prefix}.max_position': LIMIT}


def processes() -> List[tuple]:
    """Return (executable, namespace, parameters) of every process of this part."""
    out = []
    for name, settings in VARIANTS.items():
        namespace = f'{NS_LIMITS}/{name}'
        out.append(('arm_simulator', namespace, {'initial_positions': str(list(START)),
                                                 'joint_convention': 'relative'}))
        out.append(('task_priority_controller', namespace,
                    {**settings, **limit_parameters(), 'joint_convention': 'relative'}))
    return out


def joint_states_topic(name: str) -> str:
    """Return the joint_states topic of variant ``name`` (recorded by the demo's bag)."""
    return f'{NS_LIMITS}/{name}/joint_states'


class LimitsNode(Node):
    """Plays the desired velocity into both namespaces (the recorder keeps the states)."""

    def __init__(self, rate_hz: float = 50.0):
        super().__init__('demo_limits')
        self.playing = False
        self.velocity_pubs, self.rate_pubs = [], []
        for name in VARIANTS:
            namespace = f'{NS_LIMITS}/{name}'
            self.velocity_pubs.append(self.create_publisher(
                TwistStamped, f'{namespace}/ee_velocity_desired', 10))
            self.rate_pubs.append(self.create_publisher(
                Float64, f'{namespace}/second_link_height_rate_desired', 10))
            self.create_subscription(JointState, joint_states_topic(name),
                                     lambda msg, n=name: self._on_state(n, msg), 10)
        #: Per variant, the time [s] its joint2 has been at the limit while playing (by the
        #: joint_states stamps, the plant's clock).
        self.at_limit = {name: 0.0 for name in VARIANTS}
        self._last_stamp = {}
        self.create_timer(1.0 / rate_hz, self._tick)

    def _on_state(self, name, msg):
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        last, self._last_stamp[name] = self._last_stamp.get(name), stamp
        try:
            position = msg.position[list(msg.name).index(LIMITED_JOINT)]
        except (ValueError, IndexError):
            return
        if self.playing and last is not None and position > LIMIT - AT_LIMIT_TOLERANCE:
            self.at_limit[name] += max(stamp - last, 0.0)

    def both_held_the_limit(self) -> bool:
        """Tell whether each arm has been at the limit for ``AT_LIMIT_SECONDS`` while playing."""
        return all(t >= AT_LIMIT_SECONDS for t in self.at_limit.values())

    def ready(self) -> bool:
        """Tell whether both controllers subscribe to the desired velocity."""
        return all(p.get_subscription_count() for p in self.velocity_pubs + self.rate_pubs)

    def _tick(self):
        if not self.playing:
            return
        msg = TwistStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.twist.linear.x, msg.twist.linear.y = VELOCITY
        for pub in self.velocity_pubs:
            pub.publish(msg)
        for pub in self.rate_pubs:
            pub.publish(Float64(data=0.0))


def samples_from_bag(messages) -> Dict[str, list]:
    """Per variant, (t [s], positions) of its joint_states in ``read_bag``'s records."""
    topics = {joint_states_topic(name): name for name in VARIANTS}
    samples: Dict[str, list] = {name: [] for name in VARIANTS}
    for topic, _, stamp_ns, msg in messages:
        name = topics.get(topic)
        if name is not None and len(msg.position) == len(START):
            samples[name].append((stamp_ns * 1e-9, tuple(msg.position)))
    return samples


@dataclass(frozen=True)
class LimitResult:
    """How one controller did: the limit held, and the end effector's path."""

    samples: int
    max_position: float        # rad, largest joint2 position
    overshoot: float           # rad, max(0, max_position - LIMIT)
    at_limit_s: float          # s, time spent within 1 mrad of the limit
    travel: float              # m, end-effector displacement along VELOCITY
    off_path: float            # m, largest distance from the commanded line


def tip_positions(theta: np.ndarray, lengths: Sequence[float] = LINK_LENGTHS) -> np.ndarray:
    """End-effector positions [m], shape (k, 2), base frame, from relative joint angles (k, n).

    The core's arm model, the one the controllers run, so the table grades the arm they drive.
    """
    arm = PlanarArm(tuple(lengths))
    return np.array([arm.link_tip_positions(q)[-1]
                     for q in relative_to_absolute(np.atleast_2d(theta))]).reshape(-1, 2)


def analyse(samples) -> LimitResult:
    """Return the figures of merit of one variant's (t, positions) samples."""
    if len(samples) < 2:
        return LimitResult(len(samples), float('nan'), float('nan'), 0.0, float('nan'),
                           float('nan'))
    t = np.array([s[0] for s in samples])
    theta = np.array([s[1] for s in samples])
    joint = theta[:, 1]
    tip = tip_positions(theta)
    direction = np.array(VELOCITY) / np.linalg.norm(VELOCITY)
    normal = np.array([-direction[1], direction[0]])
    rel = tip - tip[0]
    near = joint > LIMIT - AT_LIMIT_TOLERANCE
    dt = np.diff(t, prepend=t[0])
    return LimitResult(len(samples), float(joint.max()), float(max(0.0, joint.max() - LIMIT)),
                       float(dt[near].sum()), float(rel[-1] @ direction),
                       float(np.abs(rel @ normal).max()))


def table(results: Dict[str, LimitResult]) -> str:
    """Markdown table of both variants."""
    lines = [f'Joint limit: {LIMITED_JOINT} <= {LIMIT} rad, desired end-effector velocity '
             f'{list(VELOCITY)} m/s', '',
             '| controller | max joint2 [rad] | past the limit [rad] | at the limit [s] | '
             'travel along v [m] | off the path [m] |', '|---|---|---|---|---|---|']
    labels = {'sns': 'sns', 'clamp': 'task_priority + clamp'}
    for name, r in results.items():
        lines.append(f'| {labels.get(name, name)} | {r.max_position:.4f} | {r.overshoot:.1e} | '
                     f'{r.at_limit_s:.2f} | {r.travel:.3f} | {r.off_path:.4f} |')
    return '\n'.join(lines)


def plot(samples: Dict[str, list], path) -> None:
    """Draw joint2 against its limit lines, and both end-effector paths, into ``path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(11, 4.5))
    FigureCanvasAgg(fig)
    ax_joint, ax_path = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    colours = {'sns': 'tab:blue', 'clamp': 'tab:red'}
    labels = {'sns': 'sns', 'clamp': 'task_priority + clamp'}
    start_tip = tip_positions(np.array([START]))[0]
    for name, data in samples.items():
        if len(data) < 2:
            continue
        t = np.array([s[0] for s in data])
        theta = np.array([s[1] for s in data])
        ax_joint.plot(t - t[0], theta[:, 1], color=colours[name], label=labels[name])
        tip = tip_positions(theta)
        ax_path.plot(tip[:, 0], tip[:, 1], color=colours[name], label=labels[name])
    ax_joint.axhline(LIMIT, color='k', linestyle='--', label=f'max_position {LIMIT} rad')
    ax_joint.set_xlabel('time [s]')
    ax_joint.set_ylabel(f'{LIMITED_JOINT} [rad] (relative)')
    ax_joint.set_title('the limited joint')
    ax_joint.legend(loc='lower right')
    reach = np.array(VELOCITY) * PLAY_SECONDS
    ax_path.plot([start_tip[0], start_tip[0] + reach[0]], [start_tip[1], start_tip[1] + reach[1]],
                 color='k', linestyle=':', label='commanded path')
    ax_path.set_aspect('equal', adjustable='datalim')
    ax_path.set_xlabel('x0 [m]')
    ax_path.set_ylabel('y0 [m]')
    ax_path.set_title('end-effector path')
    ax_path.legend(loc='best')
    fig.tight_layout()
    fig.savefig(str(path), dpi=110)
