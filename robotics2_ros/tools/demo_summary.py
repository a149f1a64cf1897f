"""Figures of merit of a demo run, computed from the recorded messages (no ROS needed).

Per 3R segment (a method, from the ``/demo/segment`` markers): the worst primary-task residual
|J1(q) qdot - v| and secondary residual |J2(q) qdot - ydot| of the commands the controller
sent, the worst joint speed (``joint_velocity_commands``), the smallest sigma(J2 P1) seen and
whether an algorithmic singularity was flagged; for the RP arm the worst |h| and |lambda|
(``constraint_state``) and, under rp_hybrid_controller, its tracking errors (see
``RPTracking``).

The residuals are recomputed here, not taken from the controller's own ``command_residuals``
(which are kept, as ``controller_max_primary_residual``, for comparison): J1 and J2 come from
the core's arm model with the run's geometry (``ArmGeometry``), at the joint_states each
command answered.  Pairing (see ``answered_states``): the controller answers every
joint_states it receives with exactly one command, in order, so the n-th command of the bag
answers the (n + d)-th joint_states of the bag for an offset d that changes only where a
message was lost; the plant reports, with each position, the command it applied on that step,
and a command is applied at the earliest on the step after the state it answered, so d + 1 is
the smallest distance, in bag indices, between a command and the first state that reports it
applied (in practice most commands are applied on the next step).  A command is graded only
where the desired velocity the controller used is not in doubt: every desired message
recorded from ``DESIRED_MARGIN_S`` before the command and its state to as long after them is
the same (not next to a switch between two values, and not on a continuously varying, e.g.
sine, profile), every desired input was fresh (recorded on both sides of the command and its
state, never more than ``FRESH_GAP_S`` apart in between), and without feedback gains (with
them, the task error the controller read would be in doubt too).  Zero commands are not
graded: the watchdog's answer no joint_states (they show in the ``commands`` count, of
non-zero commands, and in the joint speed instead).
The bag's receive times order the messages of one topic, not those
of different topics, so the pairing never relies on them.
"""

from dataclasses import asdict, dataclass, field
import json
import math
from typing import Dict, List, Optional, Sequence

import numpy as np

from robotics2_ros.tools.suite import ArmGeometry

#: Commands per block of one pairing offset (see ``answered_states``).
PAIRING_BLOCK = 20
#: Desired messages recorded this long [s] before or after a command and its state can be the
#: one the controller used: the recorder's receive times of different topics do not follow
#: the order in which the controller saw them (50 ms apart measured on a loaded machine).
DESIRED_MARGIN_S = 0.1
#: Longest gap [s] between two recorded messages of a desired input around a graded command
#: (below command_timeout, 0.1 s, less what the recorder adds to the gaps under load):
#: a stream that kept coming that densely around it was fresh for the controller (its
#: command_timeout is 0.1 s; the scenario publishes at 50 Hz).  A command answered while an
#: input had stopped (a pause of its publisher, the end of a segment) is not graded.
FRESH_GAP_S = 0.08


@dataclass
class SegmentStats:
    """Worst values over one demo segment."""

    method: str
    start_s: float = math.nan
    commands: int = 0
    graded_commands: int = 0
    max_primary_error: float = math.nan
    max_secondary_error: float = math.nan
    controller_max_primary_residual: float = 0.0
    max_joint_speed: float = 0.0
    min_sigma_j2p1: float = math.inf
    min_abs_det_je: float = math.inf
    algorithmic_flagged: bool = False


#: A hybrid-control sample is graded once its references have been constant this long [s]
#: (the law's transients: kd = 20 1/s and one or two control periods for the force).
RP_SETTLE_S = 0.5
#: The hybrid controller's inputs, judged stale from the bag as the controller judges them
#: (constraint_state always: its lambda is what is graded).
RP_INPUTS = ('line_velocity_desired', 'line_position_reference', 'contact_force_desired',
             'constraint_state')
#: rp_hybrid_controller's ``command_timeout`` when the run does not say (its default) [s].
RP_COMMAND_TIMEOUT = 0.1
#: A simulator tick is on schedule when its stamp follows the previous tick's by the median
#: interval within this fraction of it.  The controller predicts the state one median interval
#: ahead; a tick that integrated longer or shorter reports the force a few steps off the
#: prediction (about 7e-3 N per 10 ms of the demo's slide, measured), as a late effort does.
RP_SCHEDULE_TOLERANCE = 0.25


@dataclass
class RPTracking:
    """Tracking errors of rp_hybrid_controller, from its ``hybrid_control_state``.

    ``lambda - lambda_d`` uses the measured lambda the controller received (the simulator's
    ``constraint_state``) and ``ydot - v_d`` the ydot it computed from joint_states; only the
    samples whose references (v_d, lambda_d, and whether a y_r was in use) have held still for
    ``RP_SETTLE_S`` are graded (``graded``), a sine force profile never is, and none within
    ``RP_SETTLE_S`` after an ``interruption`` (a joint_states of the simulator reporting zero
    applied effort while the controller commanded one: its effort command timed out, the loop
    stalled) or after a sample answered while an input was stale (``stale``: judged from the
    recorded inputs, see ``rp_tracking``). The value of y_r is left out of "still": a position
    reference moves with v_d. NaN: nothing graded.

    Given the simulator's ticks, the force error of an answer is the plant's own: the lambda
    of the next tick, under the effort that tick applied, against the answer's lambda_d; and
    it is graded only where the loop closed on schedule (``off_schedule`` counts the others):
    that tick applied this answer's effort (not an older one: the answer came late, or was
    lost) and followed the answered tick by the median interval (``RP_SCHEDULE_TOLERANCE``).
    """

    samples: int = 0
    graded: int = 0
    max_force_error: float = math.nan
    rms_force_error: float = math.nan
    max_line_velocity_error: float = math.nan
    saturated: int = 0
    held: int = 0
    interruptions: int = 0
    stale: int = 0
    off_schedule: int = 0
    #: The largest |lambda - lambda_d| [N] over the off-schedule answers too (what a late
    #: answer or an irregular tick did to the force): reported, not held to the bound.
    max_force_error_with_off_schedule: float = math.nan


@dataclass(frozen=True)
class RPTick:
    """One tick of rp_simulator: its joint_states and constraint_state, paired by stamp."""

    stamp: float   # header stamp of the joint_states, sec + 1e-9 nanosec [s]
    effort: tuple  # the effort (tau1 [N m], f2 [N]) applied over the tick
    lam: float     # lambda [N] at the tick's state under that effort (NaN: not recorded)


def _next_ticks(ticks: Sequence[RPTick]) -> Dict[float, tuple]:
    """Return {stamp: (the next tick, whether it came on schedule)} of ticks in order."""
    if len(ticks) < 3:
        return {}
    intervals = np.diff([tick.stamp for tick in ticks])
    period = float(np.median(intervals))
    return {a.stamp: (b, abs(d - period) <= RP_SCHEDULE_TOLERANCE * period)
            for a, b, d in zip(ticks, ticks[1:], intervals)}


def _stale_at(t: float, inputs: Dict[str, np.ndarray], timeout: float) -> bool:
    """Whether an input recorded before ``t`` [s] had none recorded for ``timeout`` less margin.

    The recorder's receive times are not the controller's (``DESIRED_MARGIN_S`` apart, at most
    half the timeout): an input is taken as stale that much before the controller would.
    """
    window = timeout - min(DESIRED_MARGIN_S, 0.5 * timeout)
    for times in inputs.values():
        k = int(np.searchsorted(times, t, side='right')) - 1
        if k >= 0 and t - times[k] > window:
            return True
    return False


def rp_tracking(records: Sequence[tuple], zero_effort_times: Sequence[float] = (),
                inputs: Optional[Dict[str, Sequence[float]]] = None,
                timeout: float = RP_COMMAND_TIMEOUT,
                ticks: Sequence[RPTick] = ()) -> RPTracking:
    """Return the ``RPTracking`` of (t [s], labelled hybrid_control_state data) pairs.

    Args:
        records: the samples, in time order.
        zero_effort_times: receive times [s] of the simulator's joint_states that report zero
            applied effort, in time order.
        inputs: receive times [s] of each input of the controller (``RP_INPUTS``: the bag's
            messages), in time order; a sample is answered while stale where an input recorded
            before it has not been recorded for ``timeout`` (less a margin). An input never
            recorded before a sample counts as absent, not stale, as the controller counts it.
        timeout: the controller's ``command_timeout`` [s].
        ticks: the simulator's ticks in order (``RPTick``); with them, and a ``stamp`` in the
            records (the answered joint_states'), the force is graded at the next tick (see
            ``RPTracking``); without, on the record's ``lambda_measured``.

    """
    out = RPTracking()
    following = _next_ticks(ticks)
    late = []  # force errors of the off-schedule answers
    force, velocity = [], []
    last_refs, since = None, -math.inf
    zeros = np.asarray(zero_effort_times, dtype=float)
    inputs = {k: np.asarray(v, dtype=float) for k, v in (inputs or {}).items()}
    started = False
    last_zero = -math.inf
    for t, values in records:
        # A zero applied effort after the controller first commanded one is an interruption.
        new = zeros[(zeros > last_zero) & (zeros <= t)]
        if len(new):
            if started:
                out.interruptions += len(new)
                since = max(since, float(new[-1]))
            last_zero = float(new[-1])
        started = started or any(values.get(key, 0.0) for key in ('tau1', 'f2'))
        out.samples += 1
        if _stale_at(t, inputs, timeout):
            out.stale += 1
            since = t
            continue
        status = values.get('status', 0.0)
        out.saturated += status == 1.0
        out.held += status == 2.0
        y_r = values.get('y_reference')
        refs = (values.get('ydot_desired'), values.get('lambda_desired'),
                y_r is not None and not math.isnan(y_r))
        refs = tuple(None if v is None or v != v else v for v in refs)
        if refs != last_refs:
            last_refs, since = refs, t
        if t - since < RP_SETTLE_S or status != 0.0:
            continue
        lam, lam_d = values.get('lambda_measured', math.nan), values.get('lambda_desired')
        ydot, v_d = values.get('ydot', math.nan), values.get('ydot_desired')
        if following and 'stamp' in values:
            tick, on_time = following.get(values.get('stamp'), (None, False))
            if (tick is None or not on_time
                    or tick.effort != (values.get('tau1'), values.get('f2'))):
                out.off_schedule += 1
                if tick is not None and lam_d is not None and not math.isnan(tick.lam):
                    late.append(tick.lam - lam_d)
                continue
            lam = tick.lam
        if lam_d is None or v_d is None or math.isnan(lam) or math.isnan(ydot):
            continue
        force.append(lam - lam_d)
        velocity.append(abs(ydot - v_d))
    out.graded = len(force)
    if force or late:
        out.max_force_error_with_off_schedule = float(np.max(np.abs(force + late)))
    if force:
        out.max_force_error = float(np.max(np.abs(force)))
        out.rms_force_error = float(np.sqrt(np.mean(np.square(force))))
        out.max_line_velocity_error = float(max(velocity))
    return out


@dataclass
class DemoSummary:
    """Everything the demo prints at the end (and writes to summary.json)."""

    segments: list = field(default_factory=list)
    rp_samples: int = 0
    rp_max_abs_h: float = 0.0
    rp_max_abs_lambda: float = 0.0
    rp_max_abs_a_qdot: float = 0.0
    rp_tracking: Optional[RPTracking] = None

    def table(self) -> str:
        """Markdown table of the per-method figures, then the RP figures.

        ``commands``: non-zero commands of the segment; ``graded``: those whose residuals
        were recomputed (paired exactly with their state, desired velocity not in doubt).
        """
        rows = ['| method | commands | graded | max primary error | max secondary error | '
                'max joint speed [rad/s] | min sigma(J2 P1) | algorithmic flag | max h [m] | '
                'max lambda [N] |', '|---|---|---|---|---|---|---|---|---|---|']
        for s in self.segments:
            rows.append(
                f'| {s.method} | {s.commands} | {s.graded_commands} | '
                f'{s.max_primary_error:.2e} | '
                f'{s.max_secondary_error:.2e} | {s.max_joint_speed:.3g} | '
                f'{s.min_sigma_j2p1:.2e} | {"yes" if s.algorithmic_flagged else "no"} | '
                f'{self.rp_max_abs_h:.1e} | {self.rp_max_abs_lambda:.3g} |')
        tracking = self.rp_tracking
        if tracking is not None:
            rows += ['', '| RP hybrid control | samples | graded (references steady '
                     f'{RP_SETTLE_S:g} s) | max abs(lambda - lambda_d) [N] | rms [N] | '
                     'max abs(ydot - v_d) [m/s] | saturated | held | interruptions | '
                     'stale | off schedule | max abs(lambda - lambda_d) with them [N] |',
                     '|---|---|---|---|---|---|---|---|---|---|---|---|',
                     f'| rp_hybrid_controller | {tracking.samples} | {tracking.graded} | '
                     f'{tracking.max_force_error:.2e} | {tracking.rms_force_error:.2e} | '
                     f'{tracking.max_line_velocity_error:.2e} | {tracking.saturated} | '
                     f'{tracking.held} | {tracking.interruptions} | {tracking.stale} | '
                     f'{tracking.off_schedule} | '
                     f'{tracking.max_force_error_with_off_schedule:.2e} |']
        return '\n'.join(rows)

    def to_json(self) -> str:
        """JSON text of the summary."""
        return json.dumps(asdict(self), indent=2, allow_nan=True)


def answered_states(states_velocity: Sequence[Optional[tuple]], commands: Sequence[tuple],
                    state_range: range, command_range: range) -> Dict[int, int]:
    """Return {command index: index of the joint_states it answered} (bag indices).

    Args:
        states_velocity: the velocity of every recorded joint_states (the applied command).
        commands: every recorded command, as tuples.
        state_range, command_range: the indices to use (one segment).

    Command i answered state i + d.  d is found per block of ``PAIRING_BLOCK`` commands as
    the smallest distance between a command and the first state that reports it applied,
    minus one (a command reaches the plant on the step after its state at the earliest);
    only non-zero commands that occur once are used (a repeated value would not say which one
    was applied).  A message lost on the way (the controller's input or the recorder's)
    changes d from there on: the blocks whose d differs from a neighbour's are left out, so
    every pair returned is exact.
    """
    where = {}
    for i, c in enumerate(commands):
        where.setdefault(c, []).append(i)
    first_applied = {}
    for k in state_range:
        v = states_velocity[k]
        if v and any(v) and len(where.get(v, ())) == 1 and where[v][0] in command_range:
            first_applied.setdefault(where[v][0], k)
    blocks = [range(b, min(b + PAIRING_BLOCK, command_range.stop))
              for b in range(command_range.start, command_range.stop, PAIRING_BLOCK)]
    offsets = []
    for block in blocks:
        lags = [first_applied[i] - i for i in block if i in first_applied]
        offsets.append(min(lags) - 1 if lags else None)
    pairs = {}
    for b, (block, d) in enumerate(zip(blocks, offsets)):
        neighbours = [offsets[n] for n in (b - 1, b + 1) if 0 <= n < len(offsets)]
        if d is not None and all(n in (d, None) for n in neighbours):
            pairs.update((i, i + d) for i in block)
    return pairs


def _latest_before(times: np.ndarray, t: float) -> int:
    return int(np.searchsorted(times, t, side='right')) - 1


def _fresh(times: np.ndarray, t_from: float, t_to: float) -> bool:
    """Tell whether a desired input kept coming, densely, from before t_from to after t_to."""
    first = _latest_before(times, t_from)
    last = int(np.searchsorted(times, t_to, side='left'))
    if first < 0 or last >= len(times):
        return False
    return bool(np.diff(times[first:last + 1]).max(initial=0.0) <= FRESH_GAP_S)


def _unambiguous(times: np.ndarray, values: List[tuple], t_from: float, t_to: float):
    """Return the one desired value recorded around [t_from, t_to], or None if it changed."""
    first = _latest_before(times, t_from - DESIRED_MARGIN_S)
    last = _latest_before(times, t_to + DESIRED_MARGIN_S)
    if first < 0 or last < first:
        return None
    candidates = set(values[first:last + 1])
    return next(iter(candidates)) if len(candidates) == 1 else None


def summarize(records, ns_3r: str = '/arm3r', ns_rp: str = '/rp',
              geometry: Optional[ArmGeometry] = None, feedback_gains: Sequence[float] = (),
              rp_command_timeout: float = RP_COMMAND_TIMEOUT) -> DemoSummary:
    """Build the summary from (topic, msgtype, t_ns, message) tuples in time order.

    Args:
        records: the bag's messages (``bag_io.read_bag``).
        ns_3r, ns_rp: namespaces of the two arms.
        geometry: the 3R arm of the run (None: the nodes' defaults).
        feedback_gains: the controller's gains on task_errors; non-zero ones leave the
            residuals not recomputed (NaN), the task errors it used being unknown.
        rp_command_timeout: rp_hybrid_controller's ``command_timeout`` [s], by which its
            inputs are judged stale (``rp_tracking``).

    """
    geometry = geometry or ArmGeometry()
    summary = DemoSummary()
    current = None
    states, commands = [], []  # (t [s], values): every one recorded, for the pairing
    v_desired, ydot_desired = ([], []), ([], [])  # (times [s], values)
    spans = []  # (segment stats, first t [s], last t [s])
    hybrid = []  # (t [s], {label: value}) of the RP hybrid controller
    rp_zero_effort = []  # receive times [s] of RP joint_states reporting zero applied effort
    rp_ticks, rp_lambda = [], {}  # (stamp [s], effort) of RP joint_states; {stamp: lambda}
    rp_inputs = {}  # receive times [s] of each input of the hybrid controller
    rp_input_topics = {f'{ns_rp}/{name}': name for name in RP_INPUTS}
    for topic, _msgtype, t_ns, msg in records:
        t = t_ns * 1e-9
        if topic in rp_input_topics:
            rp_inputs.setdefault(rp_input_topics[topic], []).append(t)
        if topic == '/demo/segment':
            if spans:
                spans[-1][2] = t
            # 'done' closes the last segment; anything after it is not a method's.
            current = None if msg.data == 'done' else SegmentStats(msg.data, t)
            if current is not None:
                summary.segments.append(current)
                spans.append([current, t, math.inf])
        elif topic == f'{ns_rp}/constraint_state':
            h, a_qdot, lam = msg.data[0], msg.data[1], msg.data[2]
            summary.rp_samples += 1
            summary.rp_max_abs_h = max(summary.rp_max_abs_h, abs(h))
            summary.rp_max_abs_a_qdot = max(summary.rp_max_abs_a_qdot, abs(a_qdot))
            summary.rp_max_abs_lambda = max(summary.rp_max_abs_lambda, abs(lam))
            labels = msg.layout.dim[0].label.split(',') if msg.layout.dim else []
            if 'stamp' in labels and labels.index('stamp') < len(msg.data):
                rp_lambda[msg.data[labels.index('stamp')]] = lam
        elif topic == f'{ns_rp}/joint_states':
            if len(msg.effort) and not any(msg.effort):
                rp_zero_effort.append(t)
            rp_ticks.append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec,
                             tuple(float(v) for v in msg.effort)))
        elif topic == f'{ns_rp}/hybrid_control_state':
            labels = msg.layout.dim[0].label.split(',') if msg.layout.dim else []
            hybrid.append((t, dict(zip(labels, msg.data))))
        elif topic == f'{ns_3r}/joint_states':
            states.append((t, msg))
        elif topic == f'{ns_3r}/joint_velocity_commands':
            commands.append((t, tuple(msg.data)))
            if current is not None:
                speed = max((abs(v) for v in msg.data), default=0.0)
                if speed > 0.0:
                    current.commands += 1
                current.max_joint_speed = max(current.max_joint_speed, speed)
        elif topic == f'{ns_3r}/ee_velocity_desired':
            v_desired[0].append(t)
            v_desired[1].append((msg.twist.linear.x, msg.twist.linear.y))
        elif topic == f'{ns_3r}/second_link_height_rate_desired':
            ydot_desired[0].append(t)
            ydot_desired[1].append((msg.data,))
        elif current is None:
            continue
        elif topic == f'{ns_3r}/command_residuals':
            current.controller_max_primary_residual = max(
                current.controller_max_primary_residual, msg.data[0])
        elif topic == f'{ns_3r}/singularity_margins':
            current.min_abs_det_je = min(current.min_abs_det_je, abs(msg.data[2]))
            current.min_sigma_j2p1 = min(current.min_sigma_j2p1, msg.data[3])
        elif topic == f'{ns_3r}/singularity_flags':
            current.algorithmic_flagged |= bool(msg.data[3])
    if not any(feedback_gains):
        _grade(spans, states, commands, v_desired, ydot_desired, geometry)
    if hybrid:
        ticks = [RPTick(stamp, effort, rp_lambda.get(stamp, math.nan))
                 for stamp, effort in sorted(rp_ticks)]
        summary.rp_tracking = rp_tracking(hybrid, rp_zero_effort, rp_inputs,
                                          rp_command_timeout, ticks)
    return summary


def _grade(spans, states, commands, v_desired, ydot_desired, geometry):
    """Recompute each segment's residuals at the joint_states each command answered."""
    stack = geometry.stack()
    names = list(geometry.joint_names)
    state_t = np.array([t for t, _ in states])
    command_t = np.array([t for t, _ in commands])
    velocities = [_by_name(msg.velocity, msg.name, names) for _, msg in states]
    values = [c for _, c in commands]
    v_t, ydot_t = np.array(v_desired[0]), np.array(ydot_desired[0])
    for stats, t0, t1 in spans:
        segment_states = range(*np.searchsorted(state_t, (t0, t1)))
        segment_commands = range(*np.searchsorted(command_t, (t0, t1)))
        pairs = answered_states(velocities, values, segment_states, segment_commands)
        primary, secondary = [], []
        for i, k in sorted(pairs.items()):
            # A zero command may be the watchdog's, which answers no joint_states (and a
            # controller whose inputs are stale, 300 ms measured at the start of a loaded
            # demo, commands zero too): only commands that move are graded.
            if not any(values[i]) or not 0 <= k < len(states) or len(values[i]) != len(names):
                continue
            t_state, msg = states[k]
            t_from, t_to = sorted((t_state, command_t[i]))
            v = _unambiguous(v_t, v_desired[1], t_from, t_to)
            ydot = _unambiguous(ydot_t, ydot_desired[1], t_from, t_to)
            q = _by_name(msg.position, msg.name, names)
            if v is None or ydot is None or q is None:
                continue
            if not (_fresh(v_t, t_from, t_to) and _fresh(ydot_t, t_from, t_to)):
                continue
            j1, j2 = stack.jacobians(np.array(q))
            qdot = np.array(values[i])
            primary.append(float(np.linalg.norm(j1 @ qdot - np.array(v))))
            secondary.append(float(np.linalg.norm(j2 @ qdot - np.array(ydot))))
        stats.graded_commands = len(primary)
        if primary:
            stats.max_primary_error = max(primary)
            stats.max_secondary_error = max(secondary)


def _by_name(values, msg_names, names):
    """Values of ``names`` from a joint_states field, as a tuple; None if one is missing."""
    index = {n: k for k, n in enumerate(msg_names)}
    if not all(n in index and index[n] < len(values) for n in names):
        return None
    return tuple(float(values[index[n]]) for n in names)
