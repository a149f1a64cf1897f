"""The suite split over hosts, and the loopback profile against an intruder (issue 12).

Each "host" is a network namespace with a /dev/shm of its own (``netns_host.sh``): Fast DDS's
shared memory cannot carry anything between hosts, as between machines.  Hosts are wired with
veth pairs on 198.18.0.0/15 (the benchmarking range), inside the test's own namespaces only.
The installed executables run on them (``ip netns exec``), and ``netns_agent.py`` stands for
the operator (desired velocities), the recorder (joint_states to a file, on the plant's host)
and the intruder.  The oracle is the forward kinematics written out here in numpy, on the
joint angles the plant published.

The first tests check, without namespaces, that single-host runs get the profile by default
(scripts/env.sh, the demo's children, the launch file) and that a user's choice wins.
Namespaces need root (CI runs as root); elsewhere the tests skip and say why.  Packet loss is
injected with nftables (``numgen random mod 100 < N drop``, scripts/setup.sh installs nft as
root).  Delay cannot be injected: this kernel has no netem (sch_netem), so no test claims it.
The loss applies to every UDP packet (discovery too); what the loss test counts is what it is
about, the data samples: packets carrying an RTPS DATA submessage of a user writer (found by
its entity kind, which tells user from builtin discovery writers), seen and dropped, each way.
"""

import itertools
import json
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from executables import executable_path, wait_until

HERE = Path(__file__).resolve().parent
HOST_SCRIPT = HERE / 'netns_host.sh'
AGENT = HERE / 'netns_agent.py'
NS = '/arm3r'
# The plant as config/arm_simulator.yaml sets it up (link lengths, joint convention, start).
PLANT = yaml.safe_load((HERE.parent / 'config' / 'arm_simulator.yaml').read_text())[
    '/**/arm_simulator']['ros__parameters']
LINKS = np.array(PLANT['link_lengths'], dtype=float)  # m
START = np.array(PLANT['initial_positions'], dtype=float)  # rad, in the plant's convention
PLANT_TIMEOUT = float(PLANT['command_timeout'])  # s
#: Commanded end-effector velocity [m/s]: towards the base, away from the outstretched
#: singularity for the whole test.
EE_VELOCITY = (-0.05, 0.0)
INTRUDER_COMMAND = (0.5, 0.5, 0.5)  # rad/s
_counter = itertools.count()


# The single-host default ------------------------------------------------------------------

def _installed_profile():
    from robotics2_ros.tools.processes import share_file
    return share_file('dds', 'localhost_only.xml')


def test_the_installed_profile_is_loopback_only_with_builtin_transports_off():
    import xml.etree.ElementTree as ET
    path = _installed_profile()
    assert path.read_bytes() == (HERE.parent / 'dds' / 'localhost_only.xml').read_bytes()
    ns = {'d': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(path).getroot()
    descriptors = {d.findtext('d:transport_id', namespaces=ns): d
                   for d in root.iterfind('.//d:transport_descriptor', ns)}
    participant = root.find('.//d:participant', ns)
    assert participant.get('is_default_profile') == 'true'
    assert participant.findtext('d:rtps/d:useBuiltinTransports', namespaces=ns) == 'false'
    used = [t.text for t in participant.iterfind('d:rtps/d:userTransports/d:transport_id', ns)]
    kinds = {descriptors[t].findtext('d:type', namespaces=ns): descriptors[t] for t in used}
    assert set(kinds) == {'UDPv4', 'SHM'}, kinds
    allowed = [i.get('name') for i in kinds['UDPv4'].iterfind('d:interfaces/d:allowlist/'
                                                             'd:interface', ns)]
    assert allowed == ['127.0.0.1']


def test_children_get_the_profile_unless_the_user_chose_their_own_or_multi_host(tmp_path):
    from robotics2_ros.tools.processes import dds_environment, LoggedProcess
    base = {k: v for k, v in os.environ.items()
            if k not in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'ROBOTICS2_DDS')}
    mine = str(tmp_path / 'mine.xml')
    cases = {'default': ({}, str(_installed_profile())),
             'own file': ({'FASTRTPS_DEFAULT_PROFILES_FILE': mine}, mine),
             'multi_host': ({'ROBOTICS2_DDS': 'multi_host'}, '')}
    for case, (extra, expected) in cases.items():
        assert dds_environment({**base, **extra}).get('FASTRTPS_DEFAULT_PROFILES_FILE',
                                                      '') == expected, case
        # What a started child (the demo's processes) really sees.
        log = tmp_path / f'{case.replace(" ", "_")}.log'
        proc = LoggedProcess(case, ['sh', '-c', 'printf %s "$FASTRTPS_DEFAULT_PROFILES_FILE"'],
                             log, env={**base, **extra})
        assert proc.wait(10) == 0
        proc.stop()
        assert log.read_text() == expected, case
    with pytest.raises(ValueError, match='ROBOTICS2_DDS'):
        dds_environment({**base, 'ROBOTICS2_DDS': 'everywhere'})


@pytest.mark.parametrize('preset, expected', [
    ('unset FASTRTPS_DEFAULT_PROFILES_FILE ROBOTICS2_DDS', 'installed'),
    ('export FASTRTPS_DEFAULT_PROFILES_FILE=/tmp/mine.xml', '/tmp/mine.xml'),
    ('unset FASTRTPS_DEFAULT_PROFILES_FILE; export ROBOTICS2_DDS=multi_host', ''),
])
def test_env_sh_sets_the_profile_by_default_and_a_user_choice_wins(preset, expected):
    repo = HERE.parent
    script = f'{preset}; source scripts/env.sh; printf %s "$FASTRTPS_DEFAULT_PROFILES_FILE"'
    shell = subprocess.run(['bash', '-c', script], cwd=repo, capture_output=True, text=True,
                           check=True)
    want = str(repo / 'install/robotics2_ros/share/robotics2_ros/dds/localhost_only.xml')
    assert shell.stdout == (want if expected == 'installed' else expected)
    if expected == 'installed':
        assert Path(shell.stdout).read_bytes() == (repo / 'dds/localhost_only.xml').read_bytes()


def test_launch_file_gives_every_node_the_profile(monkeypatch, tmp_path):
    from test_docs import _launched_nodes, _load_launch_file
    monkeypatch.setenv('ROS_HOME', str(tmp_path))  # record:=true makes its output folder there
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    monkeypatch.delenv('ROBOTICS2_DDS', raising=False)
    nodes, _ = _launched_nodes(_load_launch_file(monkeypatch), record='true')
    assert {n.kwargs['executable'] for n in nodes} >= {
        'kinematics_node', 'task_priority_controller', 'arm_simulator', 'scenario', 'record'}
    for node in nodes:
        assert node.kwargs.get('additional_env') == {
            'FASTRTPS_DEFAULT_PROFILES_FILE': str(_installed_profile())}, node.kwargs
    monkeypatch.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/tmp/mine.xml')
    nodes, _ = _launched_nodes(_load_launch_file(monkeypatch))
    assert all(not n.kwargs.get('additional_env') for n in nodes)


# Hosts as network namespaces --------------------------------------------------------------

def _namespaces_unavailable():
    """Return why this process cannot create network namespaces, or None if it can."""
    if os.geteuid() != 0:
        return f'network namespaces need root (running as uid {os.geteuid()})'
    for tool in ('ip', 'unshare'):
        if shutil.which(tool) is None:
            return f'network namespaces need {tool!r} (iproute2 / util-linux), not found'
    name = f'r2probe{os.getpid()}'
    made = subprocess.run(['ip', 'netns', 'add', name], capture_output=True, text=True)
    if made.returncode != 0:
        return f'cannot create a network namespace: {made.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'del', name], capture_output=True)
    return None


_UNAVAILABLE = _namespaces_unavailable()
needs_netns = pytest.mark.skipif(_UNAVAILABLE is not None, reason=str(_UNAVAILABLE))


def _run(*cmd):
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    assert done.returncode == 0, f'{" ".join(map(str, cmd))}: {done.stderr}'
    return done.stdout


def ee_position(q):
    """End-effector position [m] in the base frame at the plant's joint positions ``q`` [rad].

    Absolute convention: link angles from x0; relative (DH): the link angles are the partial
    sums of the joint angles.
    """
    q = np.asarray(q, dtype=float)
    theta = q if PLANT['joint_convention'] == 'absolute' else np.cumsum(q)
    return np.array([np.dot(LINKS, np.cos(theta)), np.dot(LINKS, np.sin(theta))])


class Host:
    """One simulated machine: a network namespace, its own /dev/shm, its processes."""

    def __init__(self, network, role):
        self.network = network
        self.name = f'r2t{os.getpid()}_{next(_counter)}_{role}'
        self.role = role
        self.shm = Path('/dev/shm') / self.name
        self.address = None
        self.interfaces = []
        self.procs = {}
        _run('ip', 'netns', 'add', self.name)
        self.shm.mkdir()
        _run('ip', '-n', self.name, 'link', 'set', 'lo', 'up')

    def start(self, label, argv, env):
        """Start ``argv`` on this host with exactly ``env``; output to the test's folder."""
        log = open(self.network.folder / f'{self.role}_{label}.log', 'wb')
        proc = subprocess.Popen([str(HOST_SCRIPT), self.name, str(self.shm), *map(str, argv)],
                                stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)
        log.close()
        self.procs[label] = proc
        return proc

    def node(self, executable, config, env, params=None):
        """Start an installed node of the suite in /arm3r with its config file."""
        args = [executable_path(executable), '--ros-args', '-r', f'__ns:={NS}',
                '--params-file', self.network.share / 'config' / config]
        for key, value in (params or {}).items():
            args += ['-p', f'{key}:={value}']
        return self.start(executable, args, env)

    def agent(self, label, env, *args):
        """Start netns_agent.py (operator, recorder or intruder) in /arm3r."""
        return self.start(label, [sys.executable, AGENT,
                                  '--namespace', NS, *args], env)

    def link_up(self, ifname):
        """Tell whether ``ifname`` is up with a carrier (operstate UP)."""
        text = _run('ip', '-n', self.name, '-o', 'link', 'show', 'dev', ifname)
        return 'state UP' in text

    def nft(self, *rules):
        """Run ``nft`` commands in this host's namespace."""
        for rule in rules:
            _run('ip', 'netns', 'exec', self.name, 'nft', *rule.split())

    def log(self, label):
        return (self.network.folder / f'{self.role}_{label}.log').read_text(errors='replace')

    def stop_all(self):
        """Ctrl-C every process (SIGKILL after 10 s); return {label: exit code}."""
        codes = {}
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for label, proc in self.procs.items():
            try:
                codes[label] = proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                codes[label] = proc.wait(5)
        return codes

    def remove(self):
        """Kill whatever still runs in the namespace, delete it and the shared-memory folder."""
        pids = subprocess.run(['ip', 'netns', 'pids', self.name], capture_output=True,
                              text=True).stdout.split()
        for pid in pids:
            try:
                os.kill(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass
        subprocess.run(['ip', 'netns', 'del', self.name], capture_output=True)
        shutil.rmtree(self.shm, ignore_errors=True)


class Network:
    """Hosts and veth links; ``close`` stops and removes everything (also after a failure)."""

    def __init__(self, folder):
        from robotics2_ros.tools.processes import share_file
        self.folder = Path(folder)
        self.share = share_file()
        self.hosts = []
        self.links = 0

    def host(self, role):
        host = Host(self, role)
        self.hosts.append(host)
        return host

    def link(self, a, b):
        """Wire ``a`` and ``b`` with a veth pair on 198.18.<n>.0/24; a gets .1, b gets .2."""
        n = self.links = self.links + 1
        ifa, ifb = f'eth{len(a.interfaces)}', f'eth{len(b.interfaces)}'
        _run('ip', 'link', 'add', ifa, 'netns', a.name, 'type', 'veth',
             'peer', 'name', ifb, 'netns', b.name)
        for host, ifname, last in ((a, ifa, 1), (b, ifb, 2)):
            _run('ip', '-n', host.name, 'addr', 'add', f'198.18.{n}.{last}/24', 'dev', ifname)
            _run('ip', '-n', host.name, 'link', 'set', ifname, 'up')
            if not host.interfaces:
                # A host on a LAN: a default route, so multicast discovery goes out too.
                _run('ip', '-n', host.name, 'route', 'add', 'default', 'dev', ifname)
            host.interfaces.append(ifname)
            host.address = host.address or f'198.18.{n}.{last}'
        # Fast DDS lists the interfaces once, at start: a participant that starts before the
        # carrier is up announces only loopback, and the other host can never answer it.
        for host, ifname in ((a, ifa), (b, ifb)):
            assert wait_until(lambda h=host, i=ifname: h.link_up(i), 10.0), (
                f'{host.name}: {ifname} is not up')
        return ifa, ifb

    def close(self):
        """Stop every process, then remove every namespace; return {host/label: (code, log)}."""
        results = {}
        try:
            for host in self.hosts:
                for label, code in host.stop_all().items():
                    results[f'{host.role}/{label}'] = (code, host.log(label))
        finally:
            for host in self.hosts:
                host.remove()
        return results


@pytest.fixture
def network(tmp_path):
    """Hosts for one test; every namespace is removed when the test ends, pass or fail."""
    net = Network(tmp_path)
    try:
        yield net
    finally:
        results = net.close()
    leftovers = [h.name for h in net.hosts if h.name in _run('ip', 'netns', 'list')]
    assert not leftovers, f'namespaces left behind: {leftovers}'
    for name, (code, log) in results.items():
        assert 'Traceback' not in log, f'{name} printed a traceback:\n{log}'
        assert code == 0, f'{name} exited {code}:\n{log}'


def base_env(**changes):
    """Return the test's environment (own ROS_DOMAIN_ID) changed; a None value removes."""
    env = dict(os.environ)
    for key, value in changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = str(value)
    return env


def multi_host_env(peer):
    """Return the environment of a host of a split suite: no profile, subnet discovery, a peer."""
    return base_env(ROBOTICS2_DDS='multi_host', FASTRTPS_DEFAULT_PROFILES_FILE=None,
                    ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', ROS_STATIC_PEERS=peer,
                    ROS_LOCALHOST_ONLY=None)


def read_states(path):
    """Read recorded joint_states: (receipt times [s, CLOCK_MONOTONIC], positions, velocities)."""
    rows = []
    if Path(path).exists():
        for line in Path(path).read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:  # the line being written
                pass
    t = np.array([r['t'] for r in rows])
    q = np.array([r['position'] for r in rows]).reshape(-1, 3)
    v = np.array([r['velocity'] for r in rows]).reshape(-1, 3)
    return t, q, v


def ee_velocity(t, q, t0, t1):
    """Least-squares slope [m/s] of the end-effector position over [t0, t1]."""
    mask = (t >= t0) & (t <= t1)
    assert mask.sum() >= 50, f'only {mask.sum()} joint_states in [{t0:.2f}, {t1:.2f}] s'
    ee = np.array([ee_position(row) for row in q[mask]])
    return np.polyfit(t[mask], ee, 1)[0]


#: The RTPS header (20 bytes) of a UDP payload, as nft raw-payload matches: offsets in bits
#: from the transport header, whose 8 UDP bytes come first.
_RTPS_MAGIC = '@th,64,32 0x52545053'  # 'RTPS'
#: Where Fast DDS puts a DATA submessage (id 0x15) in the packets it sends: after INFO_TS
#: (0x09, 12 bytes), or after INFO_DST (0x0e, 16 bytes) and INFO_TS (both seen on the link).
#: The writer's entityKind is the DATA's 16th byte; its top two bits are 00 for a user
#: entity, 11 for the builtin ones (participant, publication and subscription discovery).
#: User writers over this link: joint_states and commands at 100 Hz, and a few packets of the
#: ROS graph's own topics (rosout, parameter_events, ros_discovery_info).  Ports tell
#: nothing: Fast DDS sent user data to the well-known user ports and to others (7000-7002).
_USER_DATA_LAYOUTS = (
    '@th,224,8 0x09 @th,320,8 0x15 @th,440,8 & 0xc0 == 0x00',
    '@th,224,8 0x0e @th,352,8 0x09 @th,448,8 0x15 @th,568,8 & 0xc0 == 0x00',
)
_LOSS_TABLE = 'inet r2loss'


def inject_loss(host, ifname, percent):
    """Drop ``percent`` % of the UDP packets on ``ifname`` of ``host``, each way, at random.

    Every UDP packet has the same chance (discovery too); the counters tell the user data
    samples from the rest (``data_counts``).
    """
    table = _LOSS_TABLE
    rules = [f'add table {table}']
    for way, hook, match in (('in', 'input', f'iifname {ifname}'),
                             ('out', 'output', f'oifname {ifname}')):
        rules += [f'add chain {table} lose_{way}']
        rules += [f'add rule {table} lose_{way} {_RTPS_MAGIC} {layout} counter drop '
                  f'comment "data_dropped_{way}"' for layout in _USER_DATA_LAYOUTS]
        rules += [f'add rule {table} lose_{way} counter drop comment "other_dropped_{way}"',
                  f'add chain {table} {way} {{ type filter hook {hook} priority 0 ; }}']
        rules += [f'add rule {table} {way} {match} meta l4proto udp {_RTPS_MAGIC} {layout} '
                  f'counter comment "data_seen_{way}"' for layout in _USER_DATA_LAYOUTS]
        rules += [f'add rule {table} {way} {match} meta l4proto udp '
                  f'numgen random mod 100 < {percent} jump lose_{way}']
    host.nft(*rules)


def data_counts(host):
    """Return {counter comment: packets} of ``inject_loss``'s rules on ``host``."""
    text = _run('ip', 'netns', 'exec', host.name, 'nft', '-j', 'list', 'table',
                *_LOSS_TABLE.split())
    counts = {}
    for item in json.loads(text)['nftables']:
        rule = item.get('rule')
        if rule and 'comment' in rule:
            packets = sum(e['counter']['packets'] for e in rule['expr'] if 'counter' in e)
            counts[rule['comment']] = counts.get(rule['comment'], 0) + packets
    return counts


def split_suite(network, loss_percent=0):
    """Plant on one host, kinematics + controller + operator on another; return the record."""
    plant, ctrl = network.host('plant'), network.host('ctrl')
    ifname, _ = network.link(plant, ctrl)
    if loss_percent:
        inject_loss(plant, ifname, loss_percent)
    record = network.folder / 'plant_states.jsonl'
    plant_env, ctrl_env = multi_host_env(ctrl.address), multi_host_env(plant.address)
    plant.node('arm_simulator', 'arm_simulator.yaml', plant_env)
    plant.agent('recorder', plant_env, '--record', record)
    ctrl.node('kinematics_node', 'kinematics.yaml', ctrl_env)
    ctrl.node('task_priority_controller', 'task_priority_controller.yaml', ctrl_env)
    ctrl.agent('operator', ctrl_env, f'--desired={EE_VELOCITY[0]},{EE_VELOCITY[1]},0.0')
    return plant, ctrl, record


def wait_for_motion(record, timeout=30.0):
    """Wait until the end-effector has moved 5 mm from the start; return that time."""
    start = ee_position(START)

    def moved():
        t, q, _ = read_states(record)
        far = [ti for ti, qi in zip(t, q) if np.linalg.norm(ee_position(qi) - start) > 0.005]
        return far[0] if far else None
    assert wait_until(lambda: moved() is not None, timeout), (
        f'the plant never moved within {timeout:g} s ({len(read_states(record)[0])} states)')
    return moved()


@pytest.mark.integration
@needs_netns
@pytest.mark.parametrize('loss_percent', [0, 10])
def test_split_suite_moves_the_end_effector_at_the_commanded_velocity(network, loss_percent):
    if loss_percent and shutil.which('nft') is None:
        pytest.fail('nft is missing: scripts/setup.sh installs nftables when run as root')
    plant, _ctrl, record = split_suite(network, loss_percent)
    t_move = wait_for_motion(record)
    time.sleep(4.5)
    t, q, v = read_states(record)
    assert np.isfinite(q).all() and np.isfinite(v).all()
    measured = ee_velocity(t, q, t_move + 0.5, t_move + 4.5)
    commanded = np.array(EE_VELOCITY)
    error = np.linalg.norm(measured - commanded)
    assert error <= 0.1 * np.linalg.norm(commanded), (
        f'end-effector velocity {measured} m/s, commanded {commanded} m/s '
        f'({loss_percent} % loss)')
    if loss_percent:
        # The loss hit the loop's own data, each way (joint_states out of the plant host,
        # commands into it), at about its rate: the loop held the velocity through it.  A
        # count of any drop would pass with the data going round the rules and only the
        # discovery traffic lost.
        counts = data_counts(plant)
        for way in ('in', 'out'):
            seen, dropped = counts[f'data_seen_{way}'], counts[f'data_dropped_{way}']
            assert seen >= 300, f'only {seen} data packets {way} over the link: {counts}'
            # 10 % of >= 300: a binomial mean of 30 or more; 3 % is 4 standard deviations off.
            assert dropped >= 0.03 * seen, (
                f'{dropped} of {seen} data packets {way} dropped at {loss_percent} %: '
                f'{counts}')


@pytest.mark.integration
@needs_netns
def test_link_cut_stops_the_plant_within_its_timeout_and_the_loop_resumes(network):
    cut_s = 2.0
    plant, _ctrl, record = split_suite(network)
    t_move = wait_for_motion(record)
    time.sleep(1.5)
    ifname = plant.interfaces[0]
    t_cut = time.monotonic()
    _run('ip', '-n', plant.name, 'link', 'set', ifname, 'down')
    time.sleep(cut_s)
    t_up = time.monotonic()
    _run('ip', '-n', plant.name, 'link', 'set', ifname, 'up')
    time.sleep(5.0)
    t, q, v = read_states(record)
    assert np.isfinite(q).all() and np.isfinite(v).all(), 'non-finite joint_states'
    # Moving before the cut, at the commanded velocity.
    before = ee_velocity(t, q, t_move + 0.3, t_cut - 0.05)
    assert np.linalg.norm(before - EE_VELOCITY) <= 0.1 * np.linalg.norm(EE_VELOCITY)
    # Stopped within command_timeout (+ one 100 Hz step and the recorder's receipt).
    stop_by = t_cut + PLANT_TIMEOUT + 0.01 + 0.04
    during = (t >= stop_by) & (t <= t_up)
    assert during.sum() >= 100, 'the recorder on the plant host lost joint_states'
    assert not np.any(v[during]), (
        f'still moving {t[during][np.any(v[during], axis=1)][-1] - t_cut:.3f} s after the cut')
    assert np.ptp(q[during], axis=0).max() == 0.0
    # The loop resumes: moving again at the commanded velocity within 5 s of the link coming up.
    after = t > t_up
    moving = after & np.any(v != 0.0, axis=1)
    assert moving.any(), 'the loop did not resume after the link came back'
    t_resume = t[moving][0]
    resumed = ee_velocity(t, q, t_resume + 0.5, t[-1])
    assert np.linalg.norm(resumed - EE_VELOCITY) <= 0.1 * np.linalg.norm(EE_VELOCITY), (
        f'after the cut: {resumed} m/s (resumed {t_resume - t_up:.2f} s after the link)')


def _intruder_run(network, profile):
    """Plant (single host) and an intruder naming it in ROS_STATIC_PEERS; return the record.

    The plant runs as scripts/test.sh and scripts/demo.sh set it up
    (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), with the loopback profile or (the control)
    without it.  The intruder is a default remote
    host: discovery on its subnet, and the plant's address as a static peer.
    """
    from robotics2_ros.tools.processes import share_file
    plant, intruder = network.host('plant'), network.host('intruder')
    network.link(plant, intruder)
    record = network.folder / f'plant_states_{"profile" if profile else "none"}.jsonl'
    plant_env = base_env(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_STATIC_PEERS=None,
                         ROS_LOCALHOST_ONLY=None,
                         FASTRTPS_DEFAULT_PROFILES_FILE=(
                             share_file('dds', 'localhost_only.xml') if profile else None),
                         ROBOTICS2_DDS=None if profile else 'multi_host')
    plant.node('arm_simulator', 'arm_simulator.yaml', plant_env)
    plant.agent('recorder', plant_env, '--record', record)
    intruder.agent('intruder', multi_host_env(plant.address),
                   '--commands=' + ','.join(map(str, INTRUDER_COMMAND)))
    return plant, record


def _max_excursion(record):
    _t, q, _v = read_states(record)
    return float(np.abs(q - START).max()) if len(q) else math.nan


@pytest.mark.integration
@needs_netns
def test_loopback_profile_keeps_a_remote_intruder_out(tmp_path):
    # Control first, without the profile: the intruder gets in and moves the arm.
    control = Network(tmp_path / 'without')
    control.folder.mkdir()
    start = time.monotonic()
    try:
        _plant, record = _intruder_run(control, profile=False)
        moved = wait_until(lambda: _max_excursion(record) > 0.2, 30.0)
        took = time.monotonic() - start
    finally:
        control.close()
    assert moved, 'control: the intruder never reached the plant without the profile'
    # With the profile: same hosts, same intruder, three times as long (at least 10 s).
    guarded = Network(tmp_path / 'with')
    guarded.folder.mkdir()
    try:
        _plant, record = _intruder_run(guarded, profile=True)
        time.sleep(max(10.0, 3.0 * took))
        t, q, v = read_states(record)
    finally:
        results = guarded.close()
    assert len(t) >= 500, f'the plant host itself got only {len(t)} joint_states'
    assert np.abs(q - START).max() == 0.0 and not np.any(v), (
        f'the intruder moved the arm by {np.abs(q - START).max():.3f} rad')
    for name, (code, log) in results.items():
        assert code == 0 and 'Traceback' not in log, f'{name} exited {code}:\n{log}'
