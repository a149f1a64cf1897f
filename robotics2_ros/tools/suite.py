"""The suite the demo and ``launch/demo.launch.py`` start: one table of processes and parameters.

Both the ``demo`` executable and the launch file build their processes from
``suite_processes``, so they start the same nodes with the same parameter files and the same
overrides (the scenario's initial positions, the controller settings of the comparison).
``run_parameters`` is what a run needs to be read back later (the arm geometry the nodes
used): the demo writes it as ``run.json`` beside the bag and ``plot`` reads it.  Output
folders default to ``$ROS_HOME/robotics2_ros/<kind>/<date-time>`` (``ROS_HOME`` defaults to
``~/.ros``, where ROS 2 keeps its own logs), outside any source tree.

``ArmGeometry`` is the 3R arm a run assumed (the nodes' defaults, or ``run.json``), for the
plots and the summary's recomputations with the core's arm model.  Nothing here creates a
node: the launch file imports it under ``ros2 launch``, and tests with stub ``launch`` modules.
"""

from dataclasses import dataclass, field
import datetime
import json
import os
from pathlib import Path
from typing import List, Optional, Tuple

import yaml

from robotics2_ros.core.arms.planar import absolute_to_relative, CONVENTIONS, PlanarArm, RELATIVE
from robotics2_ros.core.tasks.planar import ee_and_height_tasks, TaskStack
from robotics2_ros.ros.arm_parameters import arm_geometry_specs

NS_3R = '/arm3r'
NS_RP = '/rp'
#: Settings of the comparison: a joint-speed bound high enough to show the blow-up, enforced
#: by priority so that eq. (4) keeps its primary task exact when it saturates (see README).
CONTROLLER_OVERRIDES = {'joint_velocity_limit': 5.0, 'saturation': 'priority',
                        'command_timeout': 0.2}
#: The hybrid controller in the demo.  Input timeout long enough for a 50 Hz player on a
#: loaded machine (a stale input halts the command: no sliding, no pressing).  The scenario's
#: position reference y_r (the integral of v_d on the player's clock) is shown, not fed back:
#: over an unstamped topic it carries the player's timing into ydot (kp v_d x the sample's
#: lateness, 6e-3 m/s for a 20 ms jitter at kp = 100 1/s^2), and after a halt or an
#: interruption the arm is behind it, which the position loop would make up at the expense of
#: v_d for seconds (kp / kd x the lag).  The demo grades the velocity and force tracking.
RP_HYBRID_CONTROLLER_OVERRIDES = {'command_timeout': 0.5, 'position_gain': 0.0}
#: rp_simulator's effort timeout under the hybrid controller in the demo: three periods of its
#: 100 Hz loop.  An effort is an acceleration command for the state it answered: held open loop
#: while the next one is late, it moves the arm off (0.1 s held after a step of v_d carried
#: ydot 0.4 m/s past v_d; on a plateau 0.2 s held misses v_d by 1e-2 m/s and lambda_d by 2e-2 N).
#: Measured in the loop on a loaded machine, lambda_d = -10 N at 0.2 m/s: an effort applied 1 to
#: 3 periods after its state missed lambda_d by 3.7e-3 N at most, 4 to 6 periods by 5e-3 to
#: 8.7e-3 N.  Later than this the plant applies zero effort (the force on the line released, an
#: interruption of the summary) instead of holding it.
RP_HYBRID_SIMULATOR_OVERRIDES = {'command_timeout': 0.03}
#: Where the 3R arm starts when the scenario gives no ``initial_positions`` [rad, absolute link
#: angles, as scenarios give them].
DEFAULT_INITIAL_POSITIONS = (0.2, 0.9, -0.6)
#: Parameter file whose ``joint_convention`` the arm simulator's initial positions follow.
SIMULATOR_CONFIG = 'arm_simulator.yaml'
#: Name of the run-parameter file the demo writes beside its bag.
RUN_FILE = 'run.json'
#: Arm parameters recorded in ``run.json`` (those ``plot`` and the summary need).
ARM_KEYS = ('joint_names', 'joint_convention', 'link_lengths', 'height.link')


@dataclass(frozen=True)
class ProcessSpec:
    """One node executable of the suite, as ``ros2 run`` / a launch ``Node`` starts it.

    Attributes:
        executable: executable name in the package.
        namespace: ROS namespace (absolute), or None.
        config: parameter file name under the package's share/config, or None.
        params: parameter overrides (Python values: float, str, list of float).

    """

    executable: str
    namespace: Optional[str] = None
    config: Optional[str] = None
    params: dict = field(default_factory=dict)


def initial_positions(scenario, convention: str) -> Tuple[float, ...]:
    """Start of the 3R arm [rad] in ``convention``: the scenario's, else the default.

    Scenarios give ``initial_positions`` in the exercise's absolute link angles; the
    simulator takes them in its ``joint_convention`` (relative by default).
    """
    arm = scenario.parts.get('arm3r')
    start = arm.initial_positions if arm is not None else None
    start = [float(v) for v in (start or DEFAULT_INITIAL_POSITIONS)]
    if convention == RELATIVE:
        start = absolute_to_relative(start).tolist()
    return tuple(start)


def simulator_convention(config_dir: Path) -> str:
    """Return the ``joint_convention`` of the arm simulator's parameter file (or its default)."""
    values = node_parameters(config_dir, ProcessSpec('arm_simulator', config=SIMULATOR_CONFIG))
    return values.get('joint_convention', _NODE_DEFAULTS['joint_convention'])


def suite_processes(scenario, config_dir: Path) -> List[ProcessSpec]:
    """Return the node processes the scenario needs (the players and recorder not included).

    ``config_dir`` holds the parameter files (the simulator's convention is read there).
    """
    start = initial_positions(scenario, simulator_convention(config_dir))
    procs = [
        ProcessSpec('kinematics_node', NS_3R, 'kinematics.yaml'),
        ProcessSpec('task_priority_controller', NS_3R, 'task_priority_controller.yaml',
                    dict(CONTROLLER_OVERRIDES)),
        ProcessSpec('arm_simulator', NS_3R, SIMULATOR_CONFIG,
                    {'initial_positions': list(start)}),
    ]
    if 'rp_hybrid' in scenario.parts:
        procs.append(ProcessSpec('rp_simulator', NS_RP, 'rp_simulator.yaml',
                                 dict(RP_HYBRID_SIMULATOR_OVERRIDES)))
    elif 'rp' in scenario.parts:
        procs.append(ProcessSpec('rp_simulator', NS_RP, 'rp_simulator.yaml'))
    if 'rp_hybrid' in scenario.parts:
        # It answers every joint_states: the simulator's publish_rate_hz is its loop rate.
        procs.append(ProcessSpec('rp_hybrid_controller', NS_RP, 'rp_hybrid_controller.yaml',
                                 dict(RP_HYBRID_CONTROLLER_OVERRIDES)))
    return procs


def record_arguments(bag: Path, storage: str = 'mcap') -> List[str]:
    """Command-line arguments of ``record`` for a whole-suite bag at ``bag``."""
    return ['--all', '--output', str(bag), '--storage', storage]


def node_parameters(config_dir: Path, spec: ProcessSpec) -> dict:
    """Parameters a node of ``spec`` runs with: its config file's values, then the overrides."""
    values = {}
    if spec.config:
        doc = yaml.safe_load((Path(config_dir) / spec.config).read_text()) or {}
        for body in doc.values():  # one node per file: {node_name: {ros__parameters: ...}}
            values.update(flatten_parameters((body or {}).get('ros__parameters', {})))
    values.update(spec.params)
    return values


def flatten_parameters(tree: dict, prefix: str = '') -> dict:
    """Nested YAML parameters as ROS names them: ``{ee: {type: position}}`` -> ``ee.type``."""
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten_parameters(value, f'{name}.'))
        else:
            flat[name] = value
    return flat


def run_parameters(config_dir: Path, scenario) -> dict:
    """Return what a run of ``scenario`` uses (for ``run.json``): arm geometry, settings.

    The geometry is the controller's (the node whose commands the summary grades); the
    kinematics node and the simulator read the same values from their files.
    """
    by_exe = {s.executable: node_parameters(config_dir, s)
              for s in suite_processes(scenario, config_dir)}
    controller = by_exe['task_priority_controller']
    arm = {key: controller[key] for key in ARM_KEYS}
    # In the simulator's convention, as it was given them.
    arm['initial_positions'] = list(by_exe['arm_simulator']['initial_positions'])
    run = {'scenario': scenario.name, 'arm3r': arm,
           'controller': {k: controller[k] for k in sorted(controller) if k not in ARM_KEYS}}
    if 'rp_hybrid_controller' in by_exe:
        # The summary judges the hybrid controller's inputs stale by its command_timeout.
        hybrid = by_exe['rp_hybrid_controller']
        run['rp_hybrid_controller'] = {k: hybrid[k] for k in sorted(hybrid)}
    return run


def write_run_parameters(folder: Path, parameters: dict) -> Path:
    """Write ``parameters`` as ``folder/run.json``; return its path."""
    path = Path(folder) / RUN_FILE
    path.write_text(json.dumps(parameters, indent=2) + '\n')
    return path


def ros_home() -> Path:
    """ROS 2's per-user folder: ``$ROS_HOME``, else ``~/.ros``."""
    return Path(os.environ.get('ROS_HOME') or Path.home() / '.ros').expanduser()


def new_output_folder(kind: str) -> Path:
    """Create and return ``$ROS_HOME/robotics2_ros/<kind>/<date-time>``, unique per call.

    Microseconds in the name and an exclusive ``mkdir`` make two runs started in the same
    second (two launches, two demos) get two folders instead of one failing.
    """
    root = ros_home() / 'robotics2_ros' / kind
    root.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime.now().strftime('%Y_%m_%d-%H_%M_%S_%f')
    for attempt in range(1000):
        folder = root / (stamp if attempt == 0 else f'{stamp}-{attempt}')
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        return folder
    raise FileExistsError(f'no free output folder under {root}')


_NODE_DEFAULTS = {spec.name: spec.default for spec in arm_geometry_specs()}
#: The exercise's stack: the height task on the tip of link 2 (``height.link``).
_NODE_DEFAULTS['height.link'] = 2


@dataclass(frozen=True)
class ArmGeometry:
    """What the 3R nodes of a run assumed about the arm (defaults: the nodes' defaults).

    Attributes:
        link_lengths: link lengths [m], base to tip.
        joint_convention: 'absolute' (link angles from x0) or 'relative' (DH joint angles).
        height_link: link whose tip height y_a is the secondary task (1-based).
        joint_names: joint names matched in joint_states, base to tip.

    """

    link_lengths: tuple = tuple(_NODE_DEFAULTS['link_lengths'])
    joint_convention: str = _NODE_DEFAULTS['joint_convention']
    height_link: int = _NODE_DEFAULTS['height.link']
    joint_names: tuple = tuple(_NODE_DEFAULTS['joint_names'])

    def __post_init__(self):
        object.__setattr__(self, 'link_lengths', tuple(float(v) for v in self.link_lengths))
        object.__setattr__(self, 'joint_names', tuple(self.joint_names))
        if self.joint_convention not in CONVENTIONS:
            raise ValueError(f'joint_convention {self.joint_convention!r} is not one of '
                             f'{", ".join(CONVENTIONS)}')
        if len(self.joint_names) != len(self.link_lengths):
            raise ValueError(f'{len(self.joint_names)} joint names for '
                             f'{len(self.link_lengths)} links')

    def stack(self) -> TaskStack:
        """Task stack of the run (end-effector, then link-tip height) in its convention."""
        arm = PlanarArm(self.link_lengths)
        return TaskStack(arm, ee_and_height_tasks(arm, self.height_link),
                         self.joint_convention)

    @classmethod
    def from_run_file(cls, path) -> 'ArmGeometry':
        """Read the ``arm3r`` block of a ``run.json`` (missing keys: node defaults)."""
        arm = dict(json.loads(Path(path).read_text()).get('arm3r', {}))
        if 'height.link' in arm:  # the node parameter's name; older files say height_link
            arm['height_link'] = arm.pop('height.link')
        return cls(**{k: arm[k] for k in ('link_lengths', 'joint_convention', 'height_link',
                                          'joint_names') if k in arm})


def run_geometry(bag_path) -> Optional[ArmGeometry]:
    """Return the geometry of ``run.json`` beside the bag folder, None if there is none."""
    path = Path(bag_path).resolve().parent / RUN_FILE
    return ArmGeometry.from_run_file(path) if path.is_file() else None
