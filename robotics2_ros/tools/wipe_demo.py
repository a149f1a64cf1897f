"""The demo's constrained part: a 7-joint arm wipes a table, pressing with a chosen force.

Exercise 2 on a real arm (``docs/constrained-dynamics.md``, ``docs/hybrid-control.md``): under
``/wipe``, ``constrained_arm_simulator`` holds the Panda's hand (``panda_hand_tcp``) on a
horizontal table (the plane z = ``TABLE_Z`` of the base) and ``hybrid_force_controller``
presses it down while it slides.  The demo's own node (``WipeNode``) plays, at ``RATE_HZ``:

* the contact force ``lambda_d`` [N] (the table's push on the hand along its normal, up: a
  press is > 0): ``FORCES[0]`` from the start, then a half-cosine ramp to ``FORCES[1]``;
* the tangent velocity of a circle of radius ``RADIUS`` (one turn per ``PERIOD`` s, the hand
  starting on it), a wiping motion: one turn at the first force, one at the second; the turn
  rate rises and falls along half cosines over ``RAMP`` s (a step of v_d is a kick of kd |v|).

The recorder keeps the plant's joint_states and constraint_state and the played references;
this module grades them with the core's own model of the arm (the hand's velocity and
position from joint_states) into a table and a figure: lambda against lambda_d, the path on
the table, and |h|.
"""

from dataclasses import dataclass
import math
from typing import List, Optional

from geometry_msgs.msg import TwistStamped
import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from robotics2_ros.tools import urdf_demo

NS_WIPE = '/wipe'
TIP = 'panda_hand_tcp'
BASE = 'panda_link0'
START = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8)   # rad, chain order: the hand 0.41 m up, down
TABLE_Z = 0.40                   # m, the table's height in base axes (the start is projected)
FORCES = (10.0, 20.0)            # N, the press of each turn
RADIUS = 0.08                    # m
PERIOD = 4.0                     # s, one turn
SETTLE = 1.0                     # s, pressing still before the first turn
RAMP = 0.5                       # s, the half-cosine from one force to the next
RATE_HZ = 50.0                   # Hz, the references' publishing rate
#: Hz, the plant's ticks (1 ms steps) and the controller's loop: 500 Hz took most of a core
#: for the pair, and a loaded CI machine starved it into saturation (measured).
PLANT_RATE_HZ = 250.0
INPUT_TIMEOUT = 0.5              # s, the controller's input timeout (a hiccup of the player)
#: s, a force sample is graded once lambda_d has held this long (the law's transient).
GRADE_SETTLE = 0.5
#: s, the plant holds an effort this long: a stall of the controller (a loaded machine) then
#: leaves the arm on its last effort rather than on none, which under gravity drops it.
PLANT_COMMAND_TIMEOUT = 0.25
#: s, a gap this long between two efforts is an interruption of the loop: no sample is graded
#: from it to ``RECOVERY`` after it, nor near a tick that applied none, nor near an answer
#: whose status was not ok (saturated at the URDF's effort limits, halted on a stale input).
STALL = 0.05
RECOVERY = 0.5
FORCE_TOPIC = 'contact_force_desired'
VELOCITY_TOPIC = 'tangent_velocity_desired'


def play_seconds() -> float:
    """Return how long the references are played [s]: settle, two turns, the stop, a rest."""
    return SETTLE + 2.0 * PERIOD + RAMP + 0.5


def _smooth(x: float) -> float:
    """Return the half-cosine rise from 0 at ``x <= 0`` to 1 at ``x >= 1``."""
    return 0.5 * (1.0 - math.cos(math.pi * min(max(x, 0.0), 1.0)))


def _phase(turn: float) -> tuple:
    """Return (phase [rad], rate [rad/s]) ``turn`` s into the turns: ramps at both ends."""
    omega = 2.0 * math.pi / PERIOD
    total = 2.0 * PERIOD
    # The rate omega * rise(t) * fall(t); its integral by the trapezoid's pieces: a half
    # cosine ramp of length RAMP integrates to omega * RAMP / 2.
    if turn <= 0.0 or turn >= total + RAMP:
        return (0.0 if turn <= 0.0 else omega * total), 0.0
    if turn < RAMP:
        x = turn / RAMP
        return omega * RAMP * (x - math.sin(math.pi * x) / math.pi) / 2.0, omega * _smooth(x)
    if turn < total:
        return omega * (RAMP / 2.0 + turn - RAMP), omega
    x = (turn - total) / RAMP
    phase = omega * (total - RAMP / 2.0) + omega * RAMP * (
        x - (x - math.sin(math.pi * x) / math.pi) / 2.0)
    return phase, omega * (1.0 - _smooth(x))


def references(t: float) -> tuple:
    """Return (lambda_d [N], v_d (3,) [m/s]) at ``t`` [s] from the start of the play."""
    phase, rate = _phase(t - SETTLE)
    velocity = RADIUS * rate * np.array([-math.sin(phase), math.cos(phase), 0.0])
    switch = SETTLE + PERIOD
    force = FORCES[0] + (FORCES[1] - FORCES[0]) * _smooth((t - switch) / RAMP)
    return force, velocity


def chain():
    """Return the Panda's chain (``load_chain``), as the nodes build it."""
    from robotics2_ros.ros.urdf_model import load_chain
    return load_chain(urdf_demo.description(urdf_demo.PANDA), BASE, TIP)


def parameters(executable: str) -> dict:
    """Return the parameters of ``executable`` (the simulator or the controller)."""
    common = {'robot_description': urdf_demo.description(urdf_demo.PANDA),
              'base_link': BASE, 'tip_link': TIP,
              'constraint.type': 'plane', 'constraint.point': [0.0, 0.0, TABLE_Z],
              'constraint.normal': [0.0, 0.0, 1.0]}
    if executable == 'constrained_arm_simulator':
        # Paused until the controller answers: under gravity a plant without efforts falls.
        return {**common, 'initial_positions': [float(x) for x in START],
                'publish_rate_hz': PLANT_RATE_HZ, 'dt': 0.001, 'start_paused': True,
                'command_timeout': PLANT_COMMAND_TIMEOUT}
    # The default kd (20 1/s): v_d turns at 2 pi / PERIOD and, without a feed-forward of its
    # derivative, the velocity lags by |v| omega / kd, 0.01 m/s; 60 1/s at 250 Hz oscillated.
    return {**common, 'command_timeout': INPUT_TIMEOUT}


def processes() -> List[tuple]:
    """Return (executable, namespace, parameters) of every process of this part."""
    return [(exe, NS_WIPE, parameters(exe))
            for exe in ('constrained_arm_simulator', 'hybrid_force_controller')]


def recorded_topics() -> List[str]:
    """Topics of this part the bag must hold."""
    return [f'{NS_WIPE}/{name}' for name in ('joint_states', 'constraint_state', FORCE_TOPIC,
                                             VELOCITY_TOPIC, 'effort_commands',
                                             'hybrid_control_state')]


class WipeNode(Node):
    """Plays lambda_d and the circle's tangent velocity into ``/wipe``."""

    def __init__(self, rate_hz: float = RATE_HZ):
        super().__init__('demo_wipe')
        self.start: Optional[float] = None   # monotonic time of the play's start [s]
        self.force_pub = self.create_publisher(Float64, f'{NS_WIPE}/{FORCE_TOPIC}', 10)
        self.velocity_pub = self.create_publisher(TwistStamped,
                                                  f'{NS_WIPE}/{VELOCITY_TOPIC}', 10)
        self.pause_client = self.create_client(
            SetBool, f'{NS_WIPE}/constrained_arm_simulator/pause')
        self.create_timer(1.0 / rate_hz, self._tick)

    def resume_plant(self):
        """Return the future of ``~/pause false`` to the simulator (it starts paused)."""
        return self.pause_client.call_async(SetBool.Request(data=False))

    def ready(self) -> bool:
        """Tell whether the controller subscribes to both references."""
        return all(any(i.node_name == 'hybrid_force_controller'
                       for i in self.get_subscriptions_info_by_topic(f'{NS_WIPE}/{topic}'))
                   for topic in (FORCE_TOPIC, VELOCITY_TOPIC))

    def play(self, now: float):
        """Start the profile at monotonic time ``now`` [s]."""
        self.start = now

    def stop(self):
        """Stop publishing (the controller then halts: no press, no slide)."""
        self.start = None

    def _tick(self):
        import time
        if self.start is None:
            return
        force, velocity = references(time.monotonic() - self.start)
        msg = TwistStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = BASE
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(v) for v in velocity)
        self.velocity_pub.publish(msg)
        self.force_pub.publish(Float64(data=float(force)))


@dataclass
class Recorded:
    """The part's recorded samples, by receive time [s] (one clock for every topic)."""

    t: np.ndarray                # joint_states receive times
    q: np.ndarray                # (k, 7) rad, chain order
    qdot: np.ndarray             # (k, 7) rad/s
    t_constraint: np.ndarray     # constraint_state receive times
    lam: np.ndarray              # N, lambda.normal
    h: np.ndarray                # m, h.normal
    t_force: np.ndarray          # contact_force_desired receive times
    force: np.ndarray            # N
    t_velocity: np.ndarray       # tangent_velocity_desired receive times
    velocity: np.ndarray         # (m, 3) m/s
    interruptions: np.ndarray    # (j, 2) [s]: spans of a stalled loop (see ``STALL``)


def _labelled(msg, name: str) -> float:
    labels = msg.layout.dim[0].label.split(',') if msg.layout.dim else []
    return float(msg.data[labels.index(name)]) if name in labels else math.nan


def samples_from_bag(messages, joint_names) -> Recorded:
    """Return the ``Recorded`` samples of ``read_bag``'s (topic, type, t_ns, msg) records."""
    t, q, qdot, tc, lam, h, tf, force, tv, velocity = ([] for _ in range(10))
    efforts, spans = [], []
    for topic, _, t_ns, msg in messages:
        stamp = t_ns * 1e-9
        if topic == f'{NS_WIPE}/effort_commands':
            efforts.append(stamp)
        elif topic == f'{NS_WIPE}/hybrid_control_state':
            if _labelled(msg, 'status') != 0.0:  # saturated, held, halted or singular
                spans.append((stamp, stamp))
        elif topic == f'{NS_WIPE}/joint_states':
            if len(msg.effort) and not any(msg.effort):
                spans.append((stamp, stamp))  # the plant applied no effort: timed out
            index = {n: i for i, n in enumerate(msg.name)}
            if all(n in index for n in joint_names) and len(msg.velocity) == len(msg.name):
                t.append(stamp)
                q.append([msg.position[index[n]] for n in joint_names])
                qdot.append([msg.velocity[index[n]] for n in joint_names])
        elif topic == f'{NS_WIPE}/constraint_state':
            tc.append(stamp)
            lam.append(_labelled(msg, 'lambda.normal'))
            h.append(_labelled(msg, 'h.normal'))
        elif topic == f'{NS_WIPE}/{FORCE_TOPIC}':
            tf.append(stamp)
            force.append(msg.data)
        elif topic == f'{NS_WIPE}/{VELOCITY_TOPIC}':
            tv.append(stamp)
            velocity.append((msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z))
    spans += [(a, b) for a, b in zip(efforts, efforts[1:]) if b - a > STALL]
    merged = []  # one interruption per stretch: spans less than RECOVERY apart are one
    for a, b in sorted(spans):
        if merged and a <= merged[-1][1] + RECOVERY:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    n = len(joint_names)
    return Recorded(np.array(t), np.array(q).reshape(-1, n), np.array(qdot).reshape(-1, n),
                    np.array(tc), np.array(lam), np.array(h), np.array(tf), np.array(force),
                    np.array(tv), np.array(velocity).reshape(-1, 3),
                    np.array(merged, dtype=float).reshape(-1, 2))


def _interrupted(rec: Recorded, times: np.ndarray) -> np.ndarray:
    """Tell, per time, whether it falls in an interruption or ``RECOVERY`` after one."""
    out = np.zeros(len(times), dtype=bool)
    for a, b in rec.interruptions:
        out |= (times >= a) & (times <= b + RECOVERY)
    return out


def _latest(times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Return the index of the last sample of ``times`` at or before each ``at`` (-1: none)."""
    return np.searchsorted(times, at, side='right') - 1


def analyse(rec: Recorded) -> dict:
    """Return the part's figures: the force per plateau, the tangent velocity, the path, |h|."""
    out = {'samples': int(len(rec.t)), 'constraint_samples': int(len(rec.t_constraint)),
           'max_abs_h': float(np.nanmax(np.abs(rec.h))) if len(rec.h) else math.nan,
           'interruptions': int(len(rec.interruptions))}
    if not len(rec.t_force) or not len(rec.t_constraint):
        return out
    # A lambda sample is graded where lambda_d has held one value for GRADE_SETTLE (by the
    # recorded references) and the references still came (not after the play's end).
    k = _latest(rec.t_force, rec.t_constraint)
    skip = _interrupted(rec, rec.t_constraint)
    plateaus = {}
    for i, j in enumerate(k):
        if j < 0 or rec.t_constraint[i] > rec.t_force[-1] or skip[i]:
            continue
        value = rec.force[j]
        first = j
        while first > 0 and rec.force[first - 1] == value:
            first -= 1
        if rec.t_constraint[i] - rec.t_force[first] >= GRADE_SETTLE:
            plateaus.setdefault(float(value), []).append(rec.lam[i] - value)
    out['force'] = {f'{value:g}': {
        'graded': len(errors), 'max_abs_error': float(np.max(np.abs(errors))),
        'rms_error': float(np.sqrt(np.mean(np.square(errors)))),
        'max_relative_error': float(np.max(np.abs(errors)) / abs(value))}
        for value, errors in sorted(plateaus.items())}
    arm = chain().arm
    positions, speeds_error = [], []
    kv = _latest(rec.t_velocity, rec.t)
    skip = _interrupted(rec, rec.t)
    for i in range(len(rec.t)):
        kin = arm.kinematics(rec.q[i], (TIP,))
        positions.append(kin.positions[TIP])
        if kv[i] >= 0 and rec.t[i] <= rec.t_velocity[-1] and not skip[i]:
            v = kin.jacobians[TIP][:3] @ rec.qdot[i]
            speeds_error.append(np.linalg.norm(v[:2] - rec.velocity[kv[i]][:2]))
    positions = np.array(positions)
    moving = np.linalg.norm(rec.velocity, axis=1) > 0 if len(rec.velocity) else np.zeros(0)
    out['path'] = {'first': positions[0].tolist() if len(positions) else None}
    played = np.zeros(len(rec.t), dtype=bool)
    if len(positions) and moving.any():
        played = (rec.t >= rec.t_velocity[np.argmax(moving)]) & (rec.t <= rec.t_velocity[-1])
    if played.any():
        first = int(np.searchsorted(rec.t, rec.t_velocity[np.argmax(moving)]))
        start = positions[min(first, len(positions) - 1)]
        center = start[:2] - np.array([RADIUS, 0.0])
        radius = np.linalg.norm(positions[played, :2] - center, axis=1)
        out['path'].update(center=center.tolist(), min_radius=float(radius.min()),
                           max_radius=float(radius.max()),
                           max_height_error=float(np.abs(positions[:, 2] - TABLE_Z).max()))
    if speeds_error:
        out['tangent_velocity'] = {'max_error': float(np.max(speeds_error)),
                                   'median_error': float(np.median(speeds_error))}
    return out


def table(results: dict) -> str:
    """Markdown table of the part."""
    lines = [f'Wiping (Panda on the table z = {TABLE_Z} m, a circle of {RADIUS} m in '
             f'{PERIOD:g} s per turn, pressing {FORCES[0]:g} N then {FORCES[1]:g} N); '
             f'{results.get("interruptions", 0)} interruptions of the loop (an effort gap '
             f'over {STALL:g} s, none applied, or the controller not ok): not graded, nor '
             f'{RECOVERY:g} s after.', '',
             '| lambda_d [N] | graded | max abs(lambda - lambda_d) [N] | rms [N] | '
             'max relative |', '|---|---|---|---|---|']
    for value, f in results.get('force', {}).items():
        lines.append(f'| {value} | {f["graded"]} | {f["max_abs_error"]:.2e} | '
                     f'{f["rms_error"]:.2e} | {f["max_relative_error"]:.2%} |')
    path = results.get('path', {})
    velocity = results.get('tangent_velocity', {})
    lines += ['', '| max abs(h) [m] | circle radius min .. max [m] | max tangent velocity '
              'error [m/s] | median [m/s] |', '|---|---|---|---|',
              f'| {results.get("max_abs_h", math.nan):.1e} | '
              f'{path.get("min_radius", math.nan):.4f} .. {path.get("max_radius", math.nan):.4f}'
              f' | {velocity.get("max_error", math.nan):.2e} | '
              f'{velocity.get("median_error", math.nan):.2e} |']
    return '\n'.join(lines)


def plot(rec: Recorded, results: dict, path) -> None:
    """Write lambda against lambda_d, the path on the table and |h| to ``path`` (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(13, 4.2), dpi=110, layout='constrained')
    FigureCanvasAgg(fig)
    ax_force, ax_path, ax_h = fig.subplots(1, 3)
    t0 = rec.t_force[0] if len(rec.t_force) else (rec.t[0] if len(rec.t) else 0.0)
    ax_force.plot(rec.t_constraint - t0, rec.lam, lw=1.0, label='lambda (plant)')
    ax_force.step(rec.t_force - t0, rec.force, where='post', lw=1.0, ls='--',
                  label='lambda_d')
    ax_force.set(xlabel='t [s]', ylabel='N', title='Force of the table on the hand')
    ax_force.legend(fontsize=8)
    arm = chain().arm
    xy = np.array([arm.kinematics(q, (TIP,), jacobians=False).positions[TIP][:2]
                   for q in rec.q]) if len(rec.q) else np.zeros((0, 2))
    ax_path.plot(xy[:, 0], xy[:, 1], lw=1.0, label='hand')
    center = results.get('path', {}).get('center')
    if center is not None:
        phase = np.linspace(0.0, 2.0 * math.pi, 200)
        ax_path.plot(center[0] + RADIUS * np.cos(phase), center[1] + RADIUS * np.sin(phase),
                     ls=':', lw=1.0, label=f'circle r = {RADIUS} m')
    ax_path.set(xlabel='x [m]', ylabel='y [m]', title='Path on the table', aspect='equal')
    ax_path.legend(fontsize=8)
    ax_h.semilogy(rec.t_constraint - t0, np.maximum(np.abs(rec.h), 1e-18), lw=0.8)
    ax_h.set(xlabel='t [s]', ylabel='|h| [m]', title='Distance of the hand from the table')
    fig.savefig(path)

