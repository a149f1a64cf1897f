"""``demo``: the whole suite, one scenario, a rosbag, plots and a summary, in one command.

It starts, as separate processes found through the ament index (like ``ros2 run``):
kinematics_node, task_priority_controller and arm_simulator in namespace ``/arm3r``,
rp_simulator in ``/rp`` (with rp_hybrid_controller when the scenario has an ``rp_hybrid``
part), and ``record --all``; then, for each method (``extended``,
``task_priority``, ``robust``), it resets the 3R arm to the scenario's start, switches the
controller's ``method`` parameter, marks the segment on ``/demo/segment`` and plays the
scenario's 3R part with the ``scenario`` executable, while the RP part plays for the whole run.
Then (unless ``--no-limits``) the joint-limit part: the 3R nodes stop, and two
plant/controller pairs in ``/limits/sns`` and ``/limits/clamp`` get the same velocity under the
same limit on joint2 (``robotics2_ros.tools.limits_demo``).  Then (unless ``--no-urdf``) the
spatial part on real arms' URDFs (example-robot-data), five pairs under ``/urdf`` side by side:
the Panda's pose with a posture below it, sns against clamping at panda_joint1's limit, and
the UR5 through its wrist singularity with robust against task_priority
(``robotics2_ros.tools.urdf_demo``).  Then (unless ``--no-wipe``) exercise 2 on a real arm:
constrained_arm_simulator and hybrid_force_controller under ``/wipe``, the Panda's hand pressed
on a table while it wipes a circle (``robotics2_ros.tools.wipe_demo``).  At the end it stops
everything
with Ctrl-C, reads the bag back, prints the summary table and
writes summary.md/json and the plots into ``--output`` (default
``$ROS_HOME/robotics2_ros/demo/<date-time>``, ``ROS_HOME`` defaulting to ``~/.ros``: outside
the source tree), with ``run.json``, the arm parameters the nodes ran with.  The processes and
their parameters come from ``robotics2_ros.tools.suite``, as for ``launch/demo.launch.py``.
"""

import argparse
import json
import os
from pathlib import Path
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray
from std_srvs.srv import Trigger

from robotics2_ros.tools import limits_demo, urdf_demo, wipe_demo
from robotics2_ros.tools.demo_summary import RP_COMMAND_TIMEOUT, summarize
from robotics2_ros.tools.processes import dds_environment, ManagedProcess, share_file
from robotics2_ros.tools.cli import positive_float
from robotics2_ros.tools.scenario import ProfilePublisher, resolve_scenario_path
from robotics2_ros.tools.scenario_format import load_scenario, ScenarioError
from robotics2_ros.tools.suite import (
    ArmGeometry, initial_positions, new_output_folder, NS_3R, NS_RP, record_arguments,
    RUN_FILE, run_parameters, simulator_convention, suite_processes, write_run_parameters)

METHODS = ('extended', 'task_priority', 'robust')
EXPECTED_TOPICS = (
    f'{NS_3R}/joint_states', f'{NS_3R}/joint_velocity_commands', f'{NS_3R}/command_residuals',
    f'{NS_3R}/ee_velocity_desired', f'{NS_3R}/second_link_height_rate_desired',
    f'{NS_3R}/ee_position', f'{NS_3R}/second_link_height', f'{NS_3R}/task_errors',
    f'{NS_3R}/singularity_flags', f'{NS_3R}/singularity_margins',
    f'{NS_3R}/ee_position_reference', f'{NS_3R}/second_link_height_reference',
    f'{NS_RP}/joint_states', f'{NS_RP}/constraint_state', f'{NS_RP}/effort_commands',
    f'{NS_3R}/robot_description', f'{NS_3R}/markers', f'{NS_RP}/robot_description',
    f'{NS_RP}/markers', '/diagnostics', '/demo/segment')
#: Topics of rp_hybrid_controller, expected when the scenario has an ``rp_hybrid`` part.
HYBRID_TOPICS = (f'{NS_RP}/line_velocity_desired', f'{NS_RP}/contact_force_desired',
                 f'{NS_RP}/hybrid_control_state')
#: Expected too when the ``rp_hybrid`` part has ``references: true``.
HYBRID_REFERENCE_TOPIC = f'{NS_RP}/line_position_reference'
#: Scenario parts that drive the RP arm (each played by its own ``scenario`` process).
RP_PARTS = ('rp', 'rp_hybrid')


class DemoError(RuntimeError):
    """Something the demo cannot recover from (the message says what and where the logs are)."""


def parse_args(argv):
    """Parse the demo's command line."""
    parser = argparse.ArgumentParser(
        prog='demo', description='Run the robotics2_ros suite on a scenario, record a bag, '
        'print a summary and draw plots.')
    parser.add_argument('--duration', type=positive_float, default=20.0,
                        help='approximate total run time in seconds (default 20); the 3R '
                        'segments share it, at least 2.5 s each')
    parser.add_argument('--scenario', default='algorithmic_singularity',
                        help='scenario name (config/scenario_<name>.yaml) or YAML path '
                        '(default algorithmic_singularity)')
    parser.add_argument('--output', default=None,
                        help='output folder for the bag, plots and summary (default '
                        '$ROS_HOME/robotics2_ros/demo/<date-time>, ROS_HOME defaulting to '
                        '~/.ros); must not hold a bag already')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='rosbag2 storage format (default mcap)')
    parser.add_argument('--no-plots', action='store_true', help='do not draw the PNG plots')
    parser.add_argument('--no-limits', action='store_true',
                        help='skip the joint-limit part (sns against clamping, /limits/*)')
    parser.add_argument('--no-urdf', action='store_true',
                        help='skip the URDF part (Panda and UR5 from example-robot-data, '
                        '/urdf/*)')
    parser.add_argument('--no-wipe', action='store_true',
                        help='skip the constrained part (the Panda presses on a table and '
                        'wipes a circle, /wipe/*)')
    parser.add_argument('--methods', default=','.join(METHODS),
                        help='comma-separated controller methods to compare, in order '
                        f'(default {",".join(METHODS)})')
    return parser.parse_args(argv)


class DemoNode(Node):
    """In-process helper: parameters, resets, segment markers, the 3R player, progress."""

    def __init__(self, arm_part, rate_hz):
        super().__init__('demo')
        # The 3R part is played from here with the scenario executable's own player, its
        # publishers created once: a new process per segment would race DDS discovery.
        self.player = ProfilePublisher(self, {'arm3r': arm_part}, 1.0 / rate_hz)
        self.create_timer(1.0 / rate_hz, self.player.tick)
        self.segment_pub = self.create_publisher(String, '/demo/segment', 10)
        self.flags = None
        self.margins = None
        self.commands = None
        self.constraint = None
        self.create_subscription(UInt8MultiArray, f'{NS_3R}/singularity_flags',
                                 lambda m: setattr(self, 'flags', list(m.data)), 10)
        self.create_subscription(Float64MultiArray, f'{NS_3R}/singularity_margins',
                                 lambda m: setattr(self, 'margins', list(m.data)), 10)
        self.create_subscription(Float64MultiArray, f'{NS_3R}/joint_velocity_commands',
                                 lambda m: setattr(self, 'commands', list(m.data)), 10)
        self.create_subscription(Float64MultiArray, f'{NS_RP}/constraint_state',
                                 lambda m: setattr(self, 'constraint', list(m.data)), 10)
        self.reset_client = self.create_client(Trigger, f'{NS_3R}/arm_simulator/reset')


class Demo:
    """Runs one demo; ``run()`` returns the process exit code."""

    def __init__(self, options):
        self.options = options
        self.output = Path(options.output).resolve() if options.output else None
        self.methods = [m.strip() for m in options.methods.split(',') if m.strip()]
        self.rp_duration = None  # s, the RP profile's length (None: no RP part)
        self.rp_started = 0.0  # monotonic [s], about when the RP players start
        self.procs = []
        self.t0 = time.monotonic()
        self.segment = 'starting'
        self.node = None
        self.limits_node = None
        self.limits_done = False
        self.urdf_node = None
        self.urdf_done = False
        self.wipe_node = None
        self.wipe_done = False
        self.stopped = []  # processes stopped on purpose before the end
        self.executor = None
        self._last_progress = 0.0

    def resolve_output(self) -> Path:
        """Return the output folder; the default one is created on the first call."""
        if self.output is None:
            self.output = new_output_folder('demo').resolve()
        return self.output

    @property
    def bag(self) -> Path:
        """Bag folder of the run (inside the output folder)."""
        return self.resolve_output() / 'bag'

    @property
    def logs(self) -> Path:
        """Process log folder of the run (inside the output folder)."""
        return self.resolve_output() / 'logs'

    # Processes ----------------------------------------------------------------------------

    def _start(self, name, *args, namespace=None, config=None, params=None, tag=None,
               params_file=None):
        if config:
            params_file = share_file('config', config)
        log = self.logs / f'{tag or name}.log'
        proc = ManagedProcess(name, args, namespace=namespace, params_file=params_file,
                              params=params, log_path=log)
        self.procs.append(proc)
        return proc

    def _check_alive(self):
        for proc in self.procs:
            if proc.name != 'scenario' and proc not in self.stopped and not proc.running():
                raise DemoError(f'{proc.label} exited with {proc.proc.returncode}; see '
                                f'{proc.log_path}:\n{proc.log_text()[-2000:]}')

    # ROS helpers ----------------------------------------------------------------------------

    def _spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))
            self._progress()

    def _wait(self, predicate, timeout, what):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return
            self.executor.spin_once(timeout_sec=0.05)
            self._check_alive()
            self._progress()
        raise DemoError(f'timed out after {timeout:g} s waiting for {what}; logs in '
                        f'{self.logs}')

    def _future(self, future, timeout, what):
        self._wait(future.done, timeout, what)
        return future.result()

    def _set_parameters(self, node_name, values):
        client = AsyncParameterClient(self.node, node_name)
        self._wait(lambda: client.services_are_ready(), 20.0, f'{node_name} parameters')
        results = self._future(client.set_parameters(
            [Parameter(k, value=v) for k, v in values.items()]), 10.0,
            f'set_parameters on {node_name}').results
        for (key, value), result in zip(values.items(), results):
            if not result.successful:
                raise DemoError(f'{node_name} refused {key} = {value!r}: {result.reason}')

    def _recorder_has(self, topic):
        return self._node_has(topic, 'recorder')

    def _node_has(self, topic, node_name):
        return any(info.node_name == node_name
                   for info in self.node.get_subscriptions_info_by_topic(topic))

    def _progress(self, force=False):
        now = time.monotonic()
        if not force and now - self._last_progress < 1.0:
            return
        self._last_progress = now
        node = self.node
        flags = node.flags or [0] * 5
        speed = max((abs(v) for v in node.commands), default=0.0) if node.commands else 0.0
        sigma = f'{node.margins[3]:.2e}' if node.margins else '   -    '
        rp = (f'|h| {abs(node.constraint[0]):.1e} m  lambda {node.constraint[2]:+6.2f} N'
              if node.constraint else 'rp: waiting')
        line = (f'[demo] t={now - self.t0:5.1f} s  {self.segment:<13s} flags ee={flags[0]} '
                f'h={flags[1]} ext={flags[2]} alg={flags[3]} case={flags[4]}  '
                f'sigma(J2P1) {sigma}  max|qdot| {speed:6.3f} rad/s  {rp}')
        print(line, flush=True)

    # The run --------------------------------------------------------------------------------

    def run(self) -> int:
        try:
            scenario = load_scenario(resolve_scenario_path(self.options.scenario))
        except ScenarioError as err:
            print(f'[demo] {err}', file=sys.stderr)
            return 2
        if 'arm3r' not in scenario.parts:
            print(f'[demo] scenario {scenario.name} has no arm3r part', file=sys.stderr)
            return 2
        if self.bag.exists():
            print(f'[demo] {self.bag} exists already: choose another --output', file=sys.stderr)
            return 2
        self.logs.mkdir(parents=True, exist_ok=True)
        write_run_parameters(self.output, run_parameters(share_file('config'), scenario))
        print(f'[demo] scenario {scenario.name!r}: {scenario.description}')
        print(f'[demo] output in {self.output} (process logs in {self.logs})')
        # Fast DDS reads the profile variable when the first participant is made: the demo's
        # own node takes the same transport as its children (single-host unless chosen).
        try:
            os.environ.update(dds_environment())
        except ValueError as err:
            print(f'[demo] {err}', file=sys.stderr)
            return 2
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = DemoNode(scenario.parts['arm3r'], scenario.rate_hz)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        code = 0
        try:
            self._run(scenario)
        except DemoError as err:
            print(f'[demo] FAILED: {err}', file=sys.stderr)
            code = 1
        except KeyboardInterrupt:
            print('\n[demo] interrupted: shutting down', file=sys.stderr)
            code = 130
        finally:
            code = self._shutdown(code)
        if code == 0:
            code = self._report()
        return code

    def _run(self, scenario):
        arm = scenario.parts['arm3r']
        # About 13 s go to starting and stopping processes, resets and drawing the plots.
        per_segment = max(2.5, (self.options.duration - 13.0) / max(1, len(self.methods)))
        config = share_file('config')
        initial = list(initial_positions(scenario, simulator_convention(config)))
        self._start('record', *record_arguments(self.bag, self.options.storage))
        for spec in suite_processes(scenario, config):
            self._start(spec.executable, namespace=spec.namespace, config=spec.config,
                        params=spec.params)
        print('[demo] waiting for the suite to come up')
        self._wait(lambda: self.node.reset_client.service_is_ready(), 30.0,
                   'arm_simulator/reset')
        rp_parts = [part for part in RP_PARTS if part in scenario.parts]
        wanted = [t for t in EXPECTED_TOPICS if rp_parts or NS_RP not in t]
        wanted = [t for t in wanted if arm.references or 'reference' not in t]
        if 'rp_hybrid' in scenario.parts:
            inputs = list(HYBRID_TOPICS[:2])
            if scenario.parts['rp_hybrid'].references:
                inputs.append(HYBRID_REFERENCE_TOPIC)
            wanted += list(HYBRID_TOPICS) + inputs[2:]
            # The player starts once its topics have a subscriber, and the recorder is one:
            # wait for the controller itself, or the profile's start could play into nobody.
            self._wait(lambda: all(self._node_has(t, 'rp_hybrid_controller')
                                   for t in inputs), 30.0,
                       'rp_hybrid_controller to subscribe to its desired values')
        for part in rp_parts:
            # Plays until the demo stops it (its last segment is held), zeros on Ctrl-C.
            # It starts once the recorder subscribes too, so that the bag holds the whole
            # profile (under load the recorder matched 2.4 s late, and the first plateau, the
            # one graded at -5 N, was mostly missing).
            self._start('scenario', self.options.scenario, '--part', part, '--duration',
                        '86400', '--subscribers', '2', '--wait', '30',
                        tag=f'scenario_{part}')
        self.rp_duration = max((scenario.parts[part].duration for part in rp_parts),
                               default=None)
        self._wait(lambda: all(self._recorder_has(t) for t in wanted), 30.0,
                   'the recorder to subscribe to every topic of the suite')
        # The RP players start within their settle time (0.5 s) of this: their profile's 0.
        self.rp_started = time.monotonic()
        self._wait(self.node.player.ready, 30.0, 'the 3R nodes to subscribe to the player')
        self._wait(lambda: all(self._node_has(f'{NS_3R}/{t}', 'task_priority_controller')
                               for t in ('ee_velocity_desired',
                                         'second_link_height_rate_desired')), 30.0,
                   'task_priority_controller to subscribe to its desired velocities')
        self._spin_for(0.5)  # both sides of every new match settled
        for method in self.methods:
            self.segment = method
            self._set_parameters(f'{NS_3R}/task_priority_controller', {'method': method})
            self._set_parameters(f'{NS_3R}/arm_simulator', {'initial_positions': initial})
            response = self._future(self.node.reset_client.call_async(Trigger.Request()), 10.0,
                                    'arm_simulator/reset')
            if not response.success:
                raise DemoError(f'arm_simulator/reset failed: {response.message}')
            self._spin_for(0.3)
            self.node.segment_pub.publish(String(data=method))
            print(f'[demo] segment {method}: {per_segment:.1f} s')
            self.node.player.start(per_segment)
            self._wait(lambda: not self.node.player.playing, per_segment + 10.0,
                       f'the {method} segment to finish')
            self._spin_for(0.4)
            self._progress(force=True)
        self.segment = 'done'
        self.node.segment_pub.publish(String(data='done'))
        self._spin_for(0.5)
        if not self.options.no_limits:
            self._limits()
        if not self.options.no_urdf:
            self._urdf()
        if not self.options.no_wipe:
            self._wipe()

    def _stop_namespace(self, prefix):
        """Stop the processes under ``prefix`` (or labelled so) on purpose: their part is done."""
        for proc in self.procs:
            inside = proc.label == prefix or proc.label.startswith(f'{prefix}/')
            if inside and proc not in self.stopped:
                proc.stop()
                self.stopped.append(proc)

    def _limits(self):
        """Run the joint-limit part: the same velocity for sns and for clamping."""
        self.segment = 'joint limits'
        # The 3R suite has done its part: stopping it leaves the cores to the four processes
        # of this part, whose loops run at 100 Hz each.  The RP part plays on to its end.
        self.node.player.publish_zeros()
        self._stop_namespace(NS_3R)
        for executable, namespace, params in limits_demo.processes():
            self._start(executable, namespace=namespace, params=params,
                        tag=f'{namespace.strip("/").replace("/", "_")}_{executable}')
        self.limits_node = limits_demo.LimitsNode()
        self.executor.add_node(self.limits_node)
        self._wait(self.limits_node.ready, 30.0,
                   'the joint-limit controllers to subscribe to their desired velocities')
        # Each plant and its controller must have found each other too (discovery takes
        # seconds on a loaded machine): else the first second of the play moves nothing.
        for name in limits_demo.VARIANTS:
            namespace = f'{limits_demo.NS_LIMITS}/{name}'
            self._wait(lambda ns=namespace: self._node_has(f'{ns}/joint_states',
                                                           'task_priority_controller')
                       and self._node_has(f'{ns}/joint_velocity_commands', 'arm_simulator'),
                       30.0, f'the plant and the controller in {namespace} to connect')
        # The recorder finds new topics by discovery too: graded from the bag, the part must
        # not start before it records the plants (1.4 s of 4 recorded once, in CI).
        self._wait(lambda: all(self._recorder_has(limits_demo.joint_states_topic(name))
                               for name in limits_demo.VARIANTS),
                   30.0, "the recorder to subscribe to the joint-limit plants' joint_states")
        self._spin_for(0.5)
        duration = limits_demo.PLAY_SECONDS
        print(f'[demo] segment joint limits (sns and clamp, {limits_demo.LIMITED_JOINT} <= '
              f'{limits_demo.LIMIT} rad): {duration:.1f} s')
        self.limits_node.playing = True
        self._spin_for(duration)
        # On a loaded machine the loops starve and the arms reach the limit late: play on
        # until both have held it a while (or PLAY_MAX_SECONDS), so the comparison exists.
        deadline = time.monotonic() + limits_demo.PLAY_MAX_SECONDS - duration
        while not self.limits_node.both_held_the_limit() and time.monotonic() < deadline:
            self._spin_for(0.1)
        self.limits_node.playing = False
        self._spin_for(0.3)
        self.limits_done = True

    def _urdf(self):
        """Run the URDF part: five plant/controller pairs on the Panda and the UR5 at once."""
        self.segment = 'urdf arms'
        # The parts before have done theirs: their loops would only take the cores (two, on
        # a small machine) from the ten processes of this one.
        self.node.player.publish_zeros()
        self._stop_namespace(NS_3R)
        self._stop_namespace(limits_demo.NS_LIMITS)
        # The RP part too, once its profile has played: its force is graded on its last
        # plateau, which ten more loops on two cores would starve (7 mN off 7.5 N seen in CI).
        if self.rp_duration is not None:
            # Its start (rp_started) is known to the player's settle time: a second's margin.
            self._spin_for(max(0.0, self.rp_started + self.rp_duration + 1.0
                               - time.monotonic()))
            self._stop_namespace('/scenario')
            self._stop_namespace(NS_RP)
        try:
            specs = urdf_demo.processes()
        except FileNotFoundError as err:
            raise DemoError(str(err)) from err
        for executable, namespace, params in specs:
            tag = f'{namespace.strip("/").replace("/", "_")}_{executable}'
            # A URDF does not fit on a command line (-p): it goes in a params file.
            path = urdf_demo.write_params_file(params, self.resolve_output() / 'params' /
                                               f'{tag}.yaml')
            self._start(executable, namespace=namespace, params_file=path, tag=tag)
        self.urdf_node = urdf_demo.UrdfNode()
        self.executor.add_node(self.urdf_node)
        self._wait(self.urdf_node.ready, 60.0,
                   'the URDF controllers to subscribe to their desired twists')
        for name in urdf_demo.NAMES:
            namespace = urdf_demo.namespace(name)
            self._wait(lambda ns=namespace: self._node_has(f'{ns}/joint_states',
                                                           'task_priority_controller')
                       and self._node_has(f'{ns}/joint_velocity_commands', 'arm_simulator'),
                       30.0, f'the plant and the controller in {namespace} to connect')
        self._wait(lambda: all(self._recorder_has(t) for t in urdf_demo.recorded_topics()),
                   30.0, "the recorder to subscribe to the URDF part's topics")
        self._wait(lambda: all(c.service_is_ready() for c in self.urdf_node.reset_clients),
                   30.0, "the URDF plants' reset services")
        self._spin_for(0.5)
        futures = [c.call_async(Trigger.Request()) for c in self.urdf_node.reset_clients]
        self._wait(lambda: all(f.done() for f in futures), 10.0, 'the URDF plants to reset')
        failed = [f.result().message for f in futures if not f.result().success]
        if failed:
            raise DemoError(f'arm_simulator/reset failed: {failed}')
        answered = time.monotonic()
        self._wait(lambda: self.urdf_node.published_since(answered), 10.0,
                   'the URDF plants to publish their reset state')
        duration = urdf_demo.PLAY_SECONDS
        print(f'[demo] segment urdf arms (Panda pose + posture, sns and clamp at '
              f"{urdf_demo.LIMITED_JOINT}'s limit, UR5 wrist singularity with robust and "
              f'task_priority): {duration:.1f} s')
        self.urdf_node.playing = True
        self._spin_for(duration)
        self.urdf_node.stop()
        self._spin_for(0.4)
        self.urdf_done = True

    def _wipe(self):
        """Run the constrained part: the Panda presses on a table and wipes a circle."""
        self.segment = 'wipe'
        # Every part before has done its part: the two cores go to this one's 1 ms plant.
        self.node.player.publish_zeros()
        for prefix in (NS_3R, limits_demo.NS_LIMITS, urdf_demo.NS_URDF, '/scenario', NS_RP):
            self._stop_namespace(prefix)
        for executable, namespace, params in wipe_demo.processes():
            tag = f'{namespace.strip("/")}_{executable}'
            path = urdf_demo.write_params_file(params, self.resolve_output() / 'params' /
                                               f'{tag}.yaml')
            self._start(executable, namespace=namespace, params_file=path, tag=tag)
        self.wipe_node = wipe_demo.WipeNode()
        self.executor.add_node(self.wipe_node)
        self._wait(self.wipe_node.ready, 60.0,
                   'hybrid_force_controller to subscribe to its references')
        ns = wipe_demo.NS_WIPE
        self._wait(lambda: self._node_has(f'{ns}/joint_states', 'hybrid_force_controller')
                   and self._node_has(f'{ns}/effort_commands', 'constrained_arm_simulator'),
                   30.0, f'the plant and the controller in {ns} to connect')
        self._wait(lambda: all(self._recorder_has(t) for t in wipe_demo.recorded_topics()),
                   30.0, "the recorder to subscribe to the wipe part's topics")
        # The plant starts paused; the controller answers its held state (gravity
        # compensated) before it runs.
        self._wait(self.wipe_node.pause_client.service_is_ready, 30.0,
                   "the wipe plant's pause service")
        self._spin_for(0.5)
        future = self.wipe_node.resume_plant()
        self._wait(future.done, 10.0, 'the wipe plant to resume')
        if not future.result().success:
            raise DemoError(f'constrained_arm_simulator/pause failed: '
                            f'{future.result().message}')
        duration = wipe_demo.play_seconds()
        print(f'[demo] segment wipe (Panda on a table, {wipe_demo.FORCES[0]:g} N then '
              f'{wipe_demo.FORCES[1]:g} N along a circle of {wipe_demo.RADIUS} m): '
              f'{duration:.1f} s')
        self.wipe_node.play(time.monotonic())
        self._spin_for(duration)
        self.wipe_node.stop()
        self._spin_for(0.3)
        self.wipe_done = True

    def _shutdown(self, code):
        print('[demo] stopping the suite')
        # Players and the suite first, the recorder last so that it sees everything.
        if self.node is not None:
            self.node.player.publish_zeros()
        for proc in sorted(self.procs, key=lambda p: p.name == 'record'):
            exit_code = proc.stop()
            if exit_code not in (0, None) and code == 0:
                print(f'[demo] {proc.label} exited {exit_code}; see {proc.log_path}',
                      file=sys.stderr)
                code = 1
        for extra in (self.limits_node, self.urdf_node, self.wipe_node):
            if extra is not None:
                self.executor.remove_node(extra)
                extra.destroy_node()
        if self.node is not None:
            self.executor.remove_node(self.node)
            self.node.destroy_node()
            self.executor.shutdown()
        rclpy.try_shutdown()
        return code

    def _report(self) -> int:
        from robotics2_ros.tools.bag_io import read_bag
        run = json.loads((self.output / RUN_FILE).read_text())
        hybrid = run.get('rp_hybrid_controller', {})
        summary = summarize(read_bag(self.bag), NS_3R, NS_RP,
                            ArmGeometry.from_run_file(self.output / RUN_FILE),
                            run['controller']['feedback_gains'],
                            hybrid.get('command_timeout', RP_COMMAND_TIMEOUT))
        table = summary.table()
        limits_samples = None
        if self.limits_done:
            limits_samples = limits_demo.samples_from_bag(read_bag(self.bag, [
                limits_demo.joint_states_topic(name) for name in limits_demo.VARIANTS]))
            results = {k: limits_demo.analyse(v) for k, v in limits_samples.items()}
            table += '\n\n' + limits_demo.table(results)
            (self.output / 'limits.json').write_text(json.dumps(
                {k: vars(r) for k, r in results.items()}, indent=2) + '\n')
        urdf_samples = None
        if self.urdf_done:
            urdf_samples = urdf_demo.samples_from_bag(read_bag(
                self.bag, urdf_demo.recorded_topics()))
            results = urdf_demo.analyse(urdf_samples)
            table += '\n\n' + urdf_demo.table(results)
            (self.output / 'urdf.json').write_text(json.dumps(results, indent=2) + '\n')
        wipe = None
        if self.wipe_done:
            names = wipe_demo.chain().joint_names
            wipe = wipe_demo.samples_from_bag(read_bag(self.bag, wipe_demo.recorded_topics()),
                                              names)
            wipe_results = wipe_demo.analyse(wipe)
            table += '\n\n' + wipe_demo.table(wipe_results)
            (self.output / 'wipe.json').write_text(json.dumps(wipe_results, indent=2) + '\n')
        (self.output / 'summary.md').write_text(
            f'# Demo summary: scenario {self.options.scenario}\n\n{table}\n')
        (self.output / 'summary.json').write_text(summary.to_json())
        print('\n' + table + '\n')
        print(f'[demo] bag:     {self.bag}')
        print(f'[demo] summary: {self.output / "summary.md"}')
        if not self.options.no_plots:
            from robotics2_ros.tools.plot import make_figures
            paths = make_figures(self.bag, self.output / 'plots')
            if limits_samples is not None:
                paths.append(self.output / 'plots' / 'joint_limits.png')
                limits_demo.plot(limits_samples, paths[-1])
            if urdf_samples is not None:
                paths.append(self.output / 'plots' / 'urdf_arms.png')
                urdf_demo.plot(urdf_samples, paths[-1])
            if wipe is not None:
                paths.append(self.output / 'plots' / 'wipe.png')
                wipe_demo.plot(wipe, wipe_results, paths[-1])
            for path in paths:
                print(f'[demo] plot:    {path}')
        return 0


def main(args=None):
    """Entry point of the ``demo`` executable."""
    argv = remove_ros_args(args if args is not None else sys.argv)[1:]
    sys.exit(Demo(parse_args(argv)).run())


if __name__ == '__main__':
    main()
