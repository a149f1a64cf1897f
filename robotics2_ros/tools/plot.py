"""``plot``: PNG figures of a bag recorded from the suite (``record``, ``demo``, ``ros2 bag``).

Usage::

    ros2 run robotics2_ros plot BAG [--output DIR] [--namespace-3r /arm3r] [--namespace-rp /rp]
        [--run-parameters run.json] [--link-lengths L1 L2 L3] [--joint-convention absolute]
        [--height-link 2]

Figures (each skipped, with a note, when its topics are not in the bag):

* ``task_errors.png``: ee.x, ee.y, height.y [m] from ``<ns3r>/task_errors``;
* ``joint_velocity_commands.png``: qdot [rad/s] from ``<ns3r>/joint_velocity_commands``;
* ``singularity_margins.png``: |sigma_min_j1|, |norm_j2|, |det_je|, |sigma_j2p1| (log
  scale) from ``<ns3r>/singularity_margins``, with the algorithmic-singularity instants of
  ``<ns3r>/singularity_flags`` (index 3 the flag, index 4 the case) marked;
* ``arm_poses.png``: the 3R arm drawn in the plane at a few instants, from
  ``<ns3r>/joint_states``, with the core's arm model (``PlanarArm``) and the run's geometry:
  link lengths, joint convention (absolute link angles or relative DH angles) and the link
  whose tip height is the secondary task (marked), read from ``run.json`` beside the bag
  (the demo and the launch file write it), else from ``--link-lengths``,
  ``--joint-convention``, ``--height-link``, else the nodes' defaults;
* ``rp_arm.png``: q1 [rad] and q2 [m] from ``<nsrp>/joint_states``, lambda [N] and |h| [m]
  (log scale) from ``<nsrp>/constraint_state``;
* ``rp_hybrid.png``: under rp_hybrid_controller, lambda [N] (``<nsrp>/constraint_state``)
  against lambda_d, and y [m], ydot [m/s] against their references, from
  ``<nsrp>/hybrid_control_state``.

When the bag has ``/demo/segment`` (std_msgs/String, the name of the segment starting at that
instant) the segments are shaded and named in the 3R time plots.  Time is the bag (receive)
time, in seconds from the first message read.  Figures are drawn with matplotlib's
object-oriented API on the Agg canvas (no display, no pyplot state), so ``make_figures`` can
be called in-process by other tools.

Exit codes: 0 at least one figure written, 1 none of the topics in the bag, 2 bad arguments.
"""

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import sys
from typing import Callable, Dict, List, Optional, Sequence

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

from robotics2_ros.core.arms.planar import CONVENTIONS
from robotics2_ros.tools.bag_io import read_bag
from robotics2_ros.tools.suite import ArmGeometry, run_geometry

SEGMENT_TOPIC = '/demo/segment'
ERROR_LABELS = ('ee.x', 'ee.y', 'height.y')
MARGIN_LABELS = ('sigma_min_j1', 'norm_j2', 'det_je', 'sigma_j2p1')
CONSTRAINT_LABELS = ('h', 'a_qdot', 'lambda', 'kinetic_energy')
JOINTS_RP = ('rp_joint1', 'rp_joint2')
HYBRID_LABELS = ('y', 'ydot', 'y_reference', 'ydot_desired', 'y_error', 'ydot_error',
                 'lambda_desired', 'lambda_command', 'lambda_measured', 'force_integral',
                 'tau1', 'f2', 'status')
ALGORITHMIC_FLAG, ALGORITHMIC_CASE = 3, 4
CASE_NAMES = {0: 'case not named', 1: 'third link vertical', 2: 'first two links aligned',
              3: 'both'}
CASE_COLORS = {0: 'tab:gray', 1: 'tab:purple', 2: 'tab:brown', 3: 'black'}
#: |value| below this is drawn at this value on the log scales (log of 0 is undefined).
LOG_FLOOR = 1e-16
POSE_COUNT = 6
DPI = 120
#: The nodes' default arm (unit links, absolute angles, height of link 2's tip).
DEFAULT_GEOMETRY = ArmGeometry()


class Series:
    """Messages of one topic: receive times [s from the bag's first message] and messages."""

    def __init__(self):
        self.stamps_ns = []
        self.messages = []

    def __len__(self):
        return len(self.messages)


def load_topics(bag_path, topics: Sequence[str]):
    """Read ``topics`` of the bag; return ({topic: Series}, t0_ns of the first message)."""
    series = {}
    for topic, _, stamp, msg in read_bag(bag_path, topics):
        entry = series.setdefault(topic, Series())
        entry.stamps_ns.append(stamp)
        entry.messages.append(msg)
    starts = [s.stamps_ns[0] for s in series.values() if len(s)]
    return series, (min(starts) if starts else 0)


def _times(series: Series, t0_ns: int) -> np.ndarray:
    return (np.asarray(series.stamps_ns, dtype=np.int64) - t0_ns) * 1e-9


def array_labels(msg, defaults: Sequence[str]) -> List[str]:
    """Entry labels of a *MultiArray: its 'a,b,c' layout label, else ``defaults``."""
    n = len(msg.data)
    if msg.layout.dim:
        labels = msg.layout.dim[0].label.split(',')
        if len(labels) == n and all(labels):
            return labels
    return [defaults[i] if i < len(defaults) else f'[{i}]' for i in range(n)]


def _matrix(series: Series) -> np.ndarray:
    """Rows of msg.data (as float), padded with NaN to the longest message."""
    width = max(len(m.data) for m in series.messages)
    rows = np.full((len(series), width), np.nan)
    for i, msg in enumerate(series.messages):
        data = np.frombuffer(bytes(msg.data), np.uint8) if isinstance(
            msg.data, (bytes, bytearray)) else np.asarray(msg.data, dtype=float)
        rows[i, :len(data)] = data
    return rows


def joint_positions(series: Series, names: Sequence[str]) -> (np.ndarray, List[str]):
    """Positions (samples, joints) matched by name; message order if a name is missing."""
    first = list(series.messages[0].name)
    by_name = all(n in first for n in names)
    used = list(names) if by_name else first
    rows = np.full((len(series), len(used)), np.nan)
    for i, msg in enumerate(series.messages):
        if by_name:
            index = {n: k for k, n in enumerate(msg.name)}
            values = [msg.position[index[n]] if n in index and index[n] < len(msg.position)
                      else math.nan for n in used]
        else:
            values = list(msg.position[:len(used)])
        rows[i, :len(values)] = values
    return rows, used


def segments(series: Optional[Series], t0_ns: int, t_end: float):
    """(start [s], end [s], name) of the demo segments; empty without a segment topic."""
    if series is None or not len(series):
        return []
    starts = _times(series, t0_ns)
    names = [m.data for m in series.messages]
    ends = list(starts[1:]) + [max(t_end, starts[-1])]
    return [(float(s), float(e), n) for s, e, n in zip(starts, ends, names)]


def _shade_segments(ax, spans):
    colors = ('#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b')
    palette = {}
    for start, end, name in spans:
        color = palette.setdefault(name, colors[len(palette) % len(colors)])
        ax.axvspan(start, end, color=color, alpha=0.08, lw=0)
        ax.axvline(start, color=color, lw=0.8, ls=':')
        ax.text(start, 0.98, f' {name}', transform=ax.get_xaxis_transform(), va='top',
                ha='left', fontsize=8, color=color, clip_on=True)


def _new_figure(rows=1, height=4.0, sharex=True):
    fig = Figure(figsize=(10, height * rows if rows > 1 else height), dpi=DPI,
                 layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, axes


def _save(fig, output_dir: Path, name: str) -> Path:
    path = output_dir / name
    fig.savefig(path)
    return path


def labelled_columns(series: Series, labels: Sequence[str]) -> np.ndarray:
    """Rows of msg.data placed by their layout labels in ``labels`` order, NaN where absent.

    ``task_errors`` leaves out the components without a reference, so its messages do not all
    carry the same entries; an unlabelled message is taken in ``labels`` order.
    """
    rows = np.full((len(series), len(labels)), np.nan)
    column = {label: k for k, label in enumerate(labels)}
    for i, msg in enumerate(series.messages):
        names = (msg.layout.dim[0].label.split(',') if msg.layout.dim
                 and msg.layout.dim[0].label else list(labels)[:len(msg.data)])
        for name, value in zip(names, msg.data):
            if name in column:
                rows[i, column[name]] = value
    return rows


def plot_task_errors(series, t0_ns, spans, output_dir):
    """Plot the task errors ee.x, ee.y [m] and height.y [m] over time (gaps: no reference)."""
    t = _times(series, t0_ns)
    labels = list(ERROR_LABELS)
    data = labelled_columns(series, labels)
    fig, (ax,) = _new_figure()
    for k in range(data.shape[1]):
        ax.plot(t, data[:, k], label=labels[k])
    _shade_segments(ax, spans)
    ax.set_title('3R arm: task errors (reference - actual)')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('error [m]')
    ax.legend(loc='upper right')
    return _save(fig, output_dir, 'task_errors.png')


def plot_joint_velocity_commands(series, t0_ns, spans, output_dir):
    """Plot the joint velocity commands [rad/s] over time."""
    t = _times(series, t0_ns)
    data = _matrix(series)
    labels = array_labels(series.messages[0], [f'qdot{i + 1}' for i in range(data.shape[1])])
    fig, (ax,) = _new_figure()
    for k in range(data.shape[1]):
        ax.plot(t, data[:, k], label=labels[k])
    _shade_segments(ax, spans)
    ax.set_title('3R arm: joint velocity commands')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('joint velocity [rad/s]')
    ax.legend(loc='upper right')
    return _save(fig, output_dir, 'joint_velocity_commands.png')


def plot_singularity_margins(margins, flags, t0_ns, spans, output_dir):
    """Plot |margins| on a log scale, algorithmic-singularity instants marked by case."""
    fig, (ax,) = _new_figure()
    if margins is not None:
        t = _times(margins, t0_ns)
        data = np.maximum(np.abs(_matrix(margins)), LOG_FLOOR)
        labels = array_labels(margins.messages[0], MARGIN_LABELS)
        for k in range(data.shape[1]):
            ax.semilogy(t, data[:, k], label=f'|{labels[k]}|')
    else:
        ax.set_yscale('log')
        ax.set_ylim(LOG_FLOOR, 10.0)
    if flags is not None:
        t = _times(flags, t0_ns)
        data = _matrix(flags)
        singular = (data[:, ALGORITHMIC_FLAG] == 1 if data.shape[1] > ALGORITHMIC_FLAG
                    else np.zeros(len(t), bool))
        cases = (data[:, ALGORITHMIC_CASE] if data.shape[1] > ALGORITHMIC_CASE
                 else np.zeros(len(t)))
        for case in sorted(set(cases[singular].astype(int).tolist())):
            when = t[singular & (cases == case)]
            color = CASE_COLORS.get(case, 'tab:gray')
            ax.vlines(when, 0.0, 1.0, transform=ax.get_xaxis_transform(), color=color,
                      alpha=0.15, lw=1)
            ax.plot(when, np.full(len(when), 0.03), '|', markersize=14, mew=1.5, color=color,
                    transform=ax.get_xaxis_transform(),
                    label=f'algorithmic singular, case {case}: {CASE_NAMES.get(case, "?")}')
    _shade_segments(ax, spans)
    ax.set_title('3R arm: singularity margins and algorithmic singularities')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('|margin| [m/rad; det_je m³/rad³]')
    ax.legend(loc='lower right', fontsize=8)
    return _save(fig, output_dir, 'singularity_margins.png')


@dataclass
class ArmPoses:
    """What ``arm_poses.png`` draws, in the base frame [m].

    Attributes:
        times: instants of the drawn poses [s from the bag's first message], shape (k,).
        points: base, joints and tip of each drawn pose, shape (k, n + 1, 2).
        height_points: tip of the secondary task's link in each drawn pose, shape (k, 2).
        ee_path: end-effector position at every valid sample, shape (m, 2).

    """

    times: np.ndarray
    points: np.ndarray
    height_points: np.ndarray
    ee_path: np.ndarray


def arm_poses(series, t0_ns, geometry: ArmGeometry = DEFAULT_GEOMETRY,
              count=POSE_COUNT) -> Optional[ArmPoses]:
    """Return the arm at ``count`` instants spread over ``series`` (joint_states), or None.

    Joint positions are read by the geometry's joint names and turned into link angles by its
    convention; points come from the core's ``PlanarArm`` with its link lengths.
    """
    t = _times(series, t0_ns)
    q, _ = joint_positions(series, geometry.joint_names)
    n = len(geometry.link_lengths)
    valid = np.all(np.isfinite(q), axis=1) & (q.shape[1] == n)
    t, q = t[valid], q[valid]
    if not len(q):
        return None
    stack = geometry.stack()
    q_abs = np.array([stack.absolute(row, checked=True) for row in q])
    points = np.array([stack.arm.joint_positions(row) for row in q_abs])
    picks = np.unique(np.linspace(0, len(q) - 1, min(count, len(q))).round().astype(int))
    return ArmPoses(times=t[picks], points=points[picks],
                    height_points=points[picks, geometry.height_link],
                    ee_path=points[:, -1])


def arm_pose_figure(poses: ArmPoses, geometry: ArmGeometry = DEFAULT_GEOMETRY) -> Figure:
    """Draw ``poses`` (see ``arm_poses``) in the plane; return the figure (Agg canvas)."""
    fig = Figure(figsize=(7, 7), dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot(poses.ee_path[:, 0], poses.ee_path[:, 1], color='0.6', lw=1,
            label='end-effector path')
    k = len(poses.times)
    colors = [(0.15 + 0.7 * i / max(k - 1, 1), 0.3, 0.85 - 0.6 * i / max(k - 1, 1))
              for i in range(k)]
    for color, t, points, height in zip(colors, poses.times, poses.points,
                                        poses.height_points):
        ax.plot(points[:, 0], points[:, 1], '-o', color=color, lw=2, ms=4,
                label=f't = {t:.2f} s')
        ax.plot(points[-1, 0], points[-1, 1], 's', color=color, ms=6)
        ax.plot(height[0], height[1], 'D', color=color, mfc='none', ms=8)
    ax.plot([], [], 'D', color='0.3', mfc='none', ms=8,
            label=f'tip of link {geometry.height_link} (height task)')
    ax.plot(0.0, 0.0, 'k^', ms=10, label='base')
    reach = sum(geometry.link_lengths) * 1.07
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect('equal')
    ax.grid(True, alpha=0.3)
    lengths = ', '.join(f'{v:g}' for v in geometry.link_lengths)
    ax.set_title(f'3R arm poses (links {lengths} m, {geometry.joint_convention} angles)')
    ax.set_xlabel('x0 [m]')
    ax.set_ylabel('y0 [m]')
    ax.legend(loc='lower left', fontsize=8)
    return fig


def plot_arm_poses(series, t0_ns, output_dir, geometry: ArmGeometry = DEFAULT_GEOMETRY,
                   count=POSE_COUNT):
    """Draw the 3R arm in the plane at ``count`` instants, with the end-effector path."""
    poses = arm_poses(series, t0_ns, geometry, count)
    if poses is None:
        return None
    return _save(arm_pose_figure(poses, geometry), output_dir, 'arm_poses.png')


def plot_rp_arm(joints, constraint, t0_ns, output_dir, joint_names=JOINTS_RP):
    """Plot the RP arm: q1 [rad] and q2 [m], lambda [N], |h| [m] on a log scale."""
    rows = (joints is not None) + 2 * (constraint is not None)
    fig, axes = _new_figure(rows, height=3.0)
    bottom = axes[-1]
    axes = list(axes)
    if joints is not None:
        ax = axes.pop(0)
        t = _times(joints, t0_ns)
        q, names = joint_positions(joints, joint_names)
        lines = ax.plot(t, q[:, 0], color='tab:blue', label=f'q1 ({names[0]}) [rad]')
        ax.set_ylabel('q1 [rad]')
        if q.shape[1] > 1:
            right = ax.twinx()
            lines += right.plot(t, q[:, 1], color='tab:orange',
                                label=f'q2 ({names[1]}) [m]')
            right.set_ylabel('q2 [m]')
        ax.legend(lines, [line.get_label() for line in lines], loc='upper right')
        ax.set_title('RP arm: joint positions')
    if constraint is not None:
        t = _times(constraint, t0_ns)
        data = _matrix(constraint)
        labels = array_labels(constraint.messages[0], CONSTRAINT_LABELS)
        column = {name: k for k, name in enumerate(labels)}
        ax = axes.pop(0)
        k = column.get('lambda', 2)
        ax.plot(t, data[:, k] if k < data.shape[1] else np.full(len(t), np.nan),
                color='tab:green', label='lambda')
        ax.set_ylabel('lambda [N]')
        ax.set_title('RP arm: Lagrange multiplier (force of the line on the end-effector)')
        ax.legend(loc='upper right')
        ax = axes.pop(0)
        k = column.get('h', 0)
        h = data[:, k] if k < data.shape[1] else np.full(len(t), np.nan)
        floored = np.maximum(np.abs(h), LOG_FLOOR)
        ax.semilogy(t, floored, color='tab:red', label='|h(q)|')
        # Show at least six decades up to 1e-10, so rounding-level noise reads as what it is.
        top = max(1e-10, float(np.nanmax(floored)) * 10.0) if len(t) else 1e-10
        ax.set_ylim(LOG_FLOOR / 10.0, top)
        ax.set_ylabel('|h| [m]')
        ax.set_title('RP arm: constraint violation |h(q)| = |q2 cos q1 - k|')
        ax.legend(loc='upper right')
    bottom.set_xlabel('time [s]')
    return _save(fig, output_dir, 'rp_arm.png')


def plot_rp_hybrid(hybrid, constraint, t0_ns, output_dir):
    """Plot lambda vs lambda_d [N], y vs y_r [m] and ydot vs v_d [m/s] of the hybrid control."""
    t = _times(hybrid, t0_ns)
    column = {name: k for k, name in enumerate(HYBRID_LABELS)}
    data = labelled_columns(hybrid, HYBRID_LABELS)
    fig, axes = _new_figure(3, height=3.0)
    ax = axes[0]
    if constraint is not None:
        c_data = _matrix(constraint)
        labels = array_labels(constraint.messages[0], CONSTRAINT_LABELS)
        k = labels.index('lambda') if 'lambda' in labels else 2
        if k < c_data.shape[1]:
            ax.plot(_times(constraint, t0_ns), c_data[:, k], color='tab:green',
                    label='lambda (constraint_state)')
    ax.plot(t, data[:, column['lambda_desired']], color='black', linestyle='--',
            label='lambda_d')
    ax.set_ylabel('lambda [N]')
    ax.set_title('RP hybrid control: force of the line on the end-effector (pressing < 0)')
    ax.legend(loc='upper right')
    for ax, actual, reference, unit in ((axes[1], 'y', 'y_reference', 'm'),
                                        (axes[2], 'ydot', 'ydot_desired', 'm/s')):
        ax.plot(t, data[:, column[actual]], color='tab:blue', label=actual)
        ax.plot(t, data[:, column[reference]], color='black', linestyle='--',
                label=reference)
        ax.set_ylabel(f'{actual} [{unit}]')
        ax.legend(loc='upper right')
    axes[1].set_title('RP hybrid control: end-effector along the line, y = q2 sin q1')
    axes[-1].set_xlabel('time [s]')
    return _save(fig, output_dir, 'rp_hybrid.png')


def figure_topics(namespace_3r='/arm3r', namespace_rp='/rp') -> Dict[str, str]:
    """Topics read by ``make_figures``: {role: topic name}."""
    ns3 = namespace_3r.rstrip('/')
    nsrp = namespace_rp.rstrip('/')
    return {
        'errors': f'{ns3}/task_errors', 'commands': f'{ns3}/joint_velocity_commands',
        'margins': f'{ns3}/singularity_margins', 'flags': f'{ns3}/singularity_flags',
        'joints_3r': f'{ns3}/joint_states', 'joints_rp': f'{nsrp}/joint_states',
        'constraint': f'{nsrp}/constraint_state', 'segments': SEGMENT_TOPIC,
        'hybrid': f'{nsrp}/hybrid_control_state',
    }


def make_figures(bag_path, output_dir, namespace_3r='/arm3r', namespace_rp='/rp',
                 log: Callable[[str], None] = print,
                 geometry: Optional[ArmGeometry] = None) -> List[Path]:
    """Write the PNG figures of the bag at ``bag_path`` into ``output_dir``; return their paths.

    Args:
        bag_path: rosbag2 bag directory (mcap or sqlite3).
        output_dir: directory for the PNGs (created when a figure is drawn).
        namespace_3r, namespace_rp: namespaces of the 3R and RP arm topics.
        log: called with a note for every skipped figure.
        geometry: the 3R arm of the run (None: ``run.json`` beside the bag, else the nodes'
            defaults).

    Returns:
        Paths of the PNGs written (empty if the bag has none of the topics).

    """
    topics = figure_topics(namespace_3r, namespace_rp)
    series, t0_ns = load_topics(bag_path, list(topics.values()))
    if geometry is None:
        geometry = run_geometry(bag_path) or ArmGeometry()

    def get(role):
        found = series.get(topics[role])
        return found if found is not None and len(found) else None

    output_dir = Path(output_dir)
    ends = [_times(s, t0_ns)[-1] for role, s in series.items() if len(s)]
    spans = segments(get('segments'), t0_ns, max(ends) if ends else 0.0)
    written = []

    def attempt(title, needed, draw):
        missing = [topics[r] for r in needed if get(r) is None]
        if len(missing) == len(needed):
            log(f'skipped {title}: no messages on {" or ".join(missing)}')
            return
        output_dir.mkdir(parents=True, exist_ok=True)
        path = draw()
        if path is None:
            log(f'skipped {title}: no usable messages')
        else:
            written.append(path)

    attempt('task errors', ['errors'],
            lambda: plot_task_errors(get('errors'), t0_ns, spans, output_dir))
    attempt('joint velocity commands', ['commands'],
            lambda: plot_joint_velocity_commands(get('commands'), t0_ns, spans, output_dir))
    attempt('singularity margins', ['margins', 'flags'],
            lambda: plot_singularity_margins(get('margins'), get('flags'), t0_ns, spans,
                                             output_dir))
    attempt('3R arm poses', ['joints_3r'],
            lambda: plot_arm_poses(get('joints_3r'), t0_ns, output_dir, geometry))
    attempt('RP arm', ['joints_rp', 'constraint'],
            lambda: plot_rp_arm(get('joints_rp'), get('constraint'), t0_ns, output_dir))
    attempt('RP hybrid control', ['hybrid'],
            lambda: plot_rp_hybrid(get('hybrid'), get('constraint'), t0_ns, output_dir))
    return written


def argument_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``plot``."""
    parser = argparse.ArgumentParser(
        prog='plot', description='Draw PNG figures (task errors, joint velocity commands, '
        'singularity margins, 3R arm poses, RP arm state) from a rosbag2 bag of the suite.')
    parser.add_argument('bag', metavar='BAG', type=Path,
                        help='bag directory (with metadata.yaml), mcap or sqlite3')
    parser.add_argument('-o', '--output', metavar='DIR', type=Path,
                        help='directory for the PNGs (default: BAG_plots beside the bag)')
    parser.add_argument('--namespace-3r', default='/arm3r', metavar='NS',
                        help='namespace of the 3R arm topics (default: /arm3r)')
    parser.add_argument('--namespace-rp', default='/rp', metavar='NS',
                        help='namespace of the RP arm topics (default: /rp)')
    parser.add_argument('--run-parameters', metavar='FILE', type=Path,
                        help='run parameter file (default: run.json beside the bag '
                        'folder, when there is one)')
    defaults = ArmGeometry()
    parser.add_argument('--link-lengths', metavar='L', type=float, nargs='+',
                        help='3R link lengths [m], base to tip (overrides the run file; '
                        f'default {list(defaults.link_lengths)})')
    parser.add_argument('--joint-convention', choices=CONVENTIONS,
                        help='how joint_states angles are measured (overrides the run file; '
                        f'default {defaults.joint_convention})')
    parser.add_argument('--height-link', metavar='N', type=int,
                        help='link whose tip height is the secondary task (overrides the run '
                        f'file; default {defaults.height_link})')
    return parser


def geometry_from_options(options, bag: Path) -> ArmGeometry:
    """Return the run file's geometry (or the defaults) with the command-line overrides."""
    if options.run_parameters is not None:
        base = ArmGeometry.from_run_file(options.run_parameters)
    else:
        base = run_geometry(bag) or ArmGeometry()
    values = {'link_lengths': base.link_lengths, 'joint_convention': base.joint_convention,
              'height_link': base.height_link, 'joint_names': base.joint_names}
    for key in ('link_lengths', 'joint_convention', 'height_link'):
        if getattr(options, key) is not None:
            values[key] = getattr(options, key)
    if len(values['joint_names']) != len(values['link_lengths']):
        values['joint_names'] = tuple(f'joint{i + 1}' for i in range(len(values['link_lengths'])))
    geometry = ArmGeometry(**values)
    geometry.stack()  # refuses bad lengths or height link now, with the reason
    return geometry


def main(args=None) -> int:
    """Console script: write the figures, print their paths; see the module docstring."""
    parser = argument_parser()
    options = parser.parse_args(sys.argv[1:] if args is None else args)
    bag = options.bag
    if bag.is_file():  # a storage file (.mcap/.db3) given: its bag is the directory
        bag = bag.parent
    if not (bag / 'metadata.yaml').is_file():
        parser.error(f'{options.bag} is not a rosbag2 bag directory (no metadata.yaml)')
    output = options.output or bag.parent / f'{bag.resolve().name}_plots'
    try:
        geometry = geometry_from_options(options, bag)
    except (OSError, ValueError, TypeError) as err:
        parser.error(f'arm geometry: {err}')
    try:
        paths = make_figures(bag, output, options.namespace_3r, options.namespace_rp,
                             geometry=geometry)
    except Exception as err:  # unreadable bag: one clear line, no traceback
        print(f'plot: cannot read {bag}: {err}', file=sys.stderr)
        return 1
    if not paths:
        print(f'plot: {bag} has none of the topics plotted '
              f'({", ".join(figure_topics(options.namespace_3r, options.namespace_rp).values())})',
              file=sys.stderr)
        return 1
    for path in paths:
        print(path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
