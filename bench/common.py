"""What the benchmark figures share: results, statistics, timing, processes, the machine.

A figure holds ``Measure`` rows (samples of one quantity over repeats: min / median / max) and
``Ratio`` rows (a candidate against the baseline measured in the same run, with its target).
Nothing here asserts: a missed target is a row that says so.
"""

from dataclasses import dataclass, field
import datetime
import gc
import importlib.metadata
import os
from pathlib import Path
import platform
import random
import statistics
import subprocess
import sys
import time
import traceback
from typing import Callable, Optional, Sequence

from robotics2_ros.tools.processes import LoggedProcess

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent


def isolate_dds(domain_id: Optional[int] = None) -> int:
    """Put this process and its children on a DDS domain of their own, loopback only.

    Must run before rclpy is imported.  Returns the domain id (random in 1..101 unless given).
    """
    if domain_id is None:
        domain_id = random.SystemRandom().randint(1, 101)
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    return domain_id


# Results ------------------------------------------------------------------------------------

@dataclass
class Measure:
    """Samples of one quantity (one per repeat or window) in ``unit``."""

    label: str
    unit: str
    samples: Sequence[float]
    note: str = ''

    @property
    def minimum(self) -> float:
        return min(self.samples) if self.samples else float('nan')

    @property
    def median(self) -> float:
        return statistics.median(self.samples) if self.samples else float('nan')

    @property
    def maximum(self) -> float:
        return max(self.samples) if self.samples else float('nan')


@dataclass
class Ratio:
    """A figure of merit against its target; ``met`` is None where there is no target."""

    label: str
    value: float
    target: str = ''
    met: Optional[bool] = None
    spread: Optional[tuple] = None   # (low, high) over paired repeats, if any
    unit: str = 'x'


@dataclass
class Figure:
    """One numbered figure of the suite."""

    number: int
    title: str
    what: str
    measures: list = field(default_factory=list)
    ratios: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    seconds: float = 0.0
    error: str = ''


def guarded(number, title, fn, *args, **kwargs):
    """Run one figure; a failure becomes a figure that says what went wrong."""
    start = time.monotonic()
    print(f'[bench] figure {number}: {title} ...', flush=True)
    try:
        fig = fn(*args, **kwargs)
    except Exception as err:  # one broken figure must not lose the others
        traceback.print_exc()
        fig = Figure(number, title, '', error=f'{type(err).__name__}: {err}')
    fig.seconds = fig.seconds or time.monotonic() - start
    for ratio in fig.ratios:
        if ratio.target:
            verdict = {True: 'met', False: 'MISSED', None: '?'}[ratio.met]
            print(f'[bench]   {ratio.label}: {ratio.value:.4g} {ratio.unit} '
                  f'(target {ratio.target}: {verdict})', flush=True)
    print(f'[bench]   done in {fig.seconds:.0f} s', flush=True)
    return fig


def at_least(value: float, target: float) -> Optional[bool]:
    """Return value >= target (None for NaN)."""
    return None if value != value else bool(value >= target)


def at_most(value: float, target: float) -> Optional[bool]:
    """Return value <= target (None for NaN)."""
    return None if value != value else bool(value <= target)


def ratio_of_medians(numerator: Measure, denominator: Measure) -> float:
    """Return median(numerator) / median(denominator)."""
    return numerator.median / denominator.median


def paired_spread(numerator: Sequence[float], denominator: Sequence[float]) -> tuple:
    """Return (min, max) of the per-repeat ratios of two interleaved sample lists."""
    ratios = [a / b for a, b in zip(numerator, denominator) if b]
    return (min(ratios), max(ratios)) if ratios else None


def percentile(sorted_values: Sequence[float], p: float) -> float:
    """Return the p-th percentile (0..100, nearest rank) of already sorted values."""
    if not sorted_values:
        return float('nan')
    index = min(len(sorted_values) - 1, max(0, int(round(p / 100.0 * len(sorted_values))) - 1))
    return sorted_values[index]


# Timing -------------------------------------------------------------------------------------

def interleaved_timings(candidates: dict, repeats: int, warmup: int = 1) -> dict:
    """Time each ``candidates[name]() -> count`` ``repeats`` times, interleaved.

    Each call runs some work and returns how many operations it did; the sample is seconds per
    operation.  Repeats rotate through the candidates (a, b, c, a, b, c, ...) so that a change of
    machine load hits them alike; the garbage collector is off while timing, as in timeit.
    Returns {name: [seconds per operation, ...]}.
    """
    names = list(candidates)
    samples = {name: [] for name in names}
    for _ in range(warmup):
        for name in names:
            candidates[name]()
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            for name in names:
                start = time.perf_counter()
                count = candidates[name]()
                samples[name].append((time.perf_counter() - start) / count)
    finally:
        if gc_was_enabled:
            gc.enable()
    return samples


# Processes ----------------------------------------------------------------------------------

class BenchProcess(LoggedProcess):
    """A process of the benchmark in its own process group, output to a log file."""

    def __init__(self, label: str, cmd: Sequence[str], log_path: Path):
        super().__init__(label, cmd, log_path)

    def log_tail(self, chars: int = 1500) -> str:
        return self.log_path.read_text(errors='replace')[-chars:]


def project_process(name: str, log_dir: Path, args: Sequence[str] = (),
                    namespace: Optional[str] = None, config: Optional[str] = None,
                    params: Optional[dict] = None, label: Optional[str] = None) -> BenchProcess:
    """Start an installed executable of robotics2_ros as ``ros2 run`` finds it (ament index)."""
    from robotics2_ros.tools.processes import executable, share_file
    cmd = [str(executable(name)), *args]
    ros_args = []
    if namespace:
        ros_args += ['-r', f'__ns:={namespace}']
    if config:
        ros_args += ['--params-file', str(share_file('config', config))]
    for key, value in (params or {}).items():
        ros_args += ['-p', f'{key}:={value}']
    if ros_args:
        cmd += ['--ros-args', *ros_args]
    label = label or f'{namespace or ""}/{name}'
    return BenchProcess(label, cmd, log_dir / f'{label.strip("/").replace("/", "_")}.log')


def bench_script(script: str, log_dir: Path, args: Sequence[str] = (),
                 namespace: Optional[str] = None, label: Optional[str] = None) -> BenchProcess:
    """Start one of the bench/ scripts with this interpreter."""
    cmd = [sys.executable, str(BENCH / script), *args]
    if namespace:
        cmd += ['--ros-args', '-r', f'__ns:={namespace}']
    label = label or f'{namespace or ""}/{Path(script).stem}'
    return BenchProcess(label, cmd, log_dir / f'{label.strip("/").replace("/", "_")}.log')


def wait_until(predicate: Callable[[], bool], timeout: float, step: Callable = None) -> bool:
    """Poll ``predicate`` (calling ``step()`` or sleeping 20 ms between) until true or timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if step is not None:
            step()
        else:
            time.sleep(0.02)
    return bool(predicate())


# The machine --------------------------------------------------------------------------------

def _version(*distributions: str) -> str:
    for name in distributions:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return 'not installed'


def cpu_model() -> str:
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def git_revision() -> str:
    try:
        head = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=REPO, text=True,
                              capture_output=True, timeout=10).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain'], cwd=REPO, text=True,
                               capture_output=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return f'{head}{" + uncommitted changes" if dirty else ""}' if head else 'unknown'


def install_matches_source() -> str:
    """Tell whether install/ holds the robotics2_ros sources of the work tree (colcon build)."""
    try:
        from robotics2_ros.tools.processes import executable
        site = Path(executable('demo')).parents[2]
    except Exception as err:  # not built, not sourced
        return f'no install found ({err})'
    installed = list(site.glob('lib/python*/site-packages/robotics2_ros'))
    if not installed:
        return 'no installed package found'
    stale = [p.name for p in sorted((REPO / 'robotics2_ros').glob('*.py'))
             if not (installed[0] / p.name).is_file()
             or (installed[0] / p.name).read_bytes() != p.read_bytes()]
    if stale:
        return f'NO, stale or missing: {", ".join(stale)} (run scripts/setup.sh)'
    return 'yes'


def machine_info() -> dict:
    """Return the facts that go on top of results.md."""
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    return {
        'date': datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC'),
        'cpu': cpu_model(),
        'cores': f'{os.cpu_count()} logical, {affinity} usable by this process',
        'load average (1, 5, 15 min) at start': ', '.join(f'{x:.2f}' for x in os.getloadavg()),
        'os': platform.platform(),
        'python': platform.python_version(),
        'numpy': _version('numpy'),
        'mujoco': _version('mujoco'),
        'rclpy': _version('ros-jazzy-rclpy', 'rclpy'),
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'git': git_revision(),
        'install/ matches the work tree': install_matches_source(),
    }


# Markdown -----------------------------------------------------------------------------------

def fmt(value: float, unit: str = '') -> str:
    """Format a number compactly (3 significant digits, scientific when tiny or huge)."""
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if value != value:
        return 'n/a'
    magnitude = abs(value)
    if magnitude != 0.0 and (magnitude < 1e-3 or magnitude >= 1e6):
        return f'{value:.2e}'
    if magnitude >= 1000:
        return f'{value:.0f}'
    return f'{value:.4g}'


def cell(text: str) -> str:
    """Escape a table cell (a literal | would end it)."""
    return str(text).replace('|', '\\|')


def met_text(met: Optional[bool]) -> str:
    return {True: '**met**', False: '**missed**', None: '-'}[met]


def render(figures: Sequence[Figure], machine: dict, command: str, seconds: float,
           options: str) -> str:
    """Return results.md."""
    lines = ['# Benchmark results', '',
             f'Written by `{command}` ({options}) in {seconds:.0f} s. Every figure is a ratio '
             'against a baseline measured in the same run; min / median / max are over the '
             'repeats (or windows) of that run. What each figure means: `bench/README.md`.',
             '', '## Machine', '', '| | |', '|---|---|']
    lines += [f'| {key} | {value} |' for key, value in machine.items()]
    lines += ['', '## Targets', '', '| figure | ratio | value | target | met |',
              '|---|---|---|---|---|']
    for fig in figures:
        for ratio in fig.ratios:
            if ratio.target:
                lines.append(f'| {fig.number}. {cell(fig.title)} | {cell(ratio.label)} | '
                             f'{fmt(ratio.value)} {ratio.unit} | {cell(ratio.target)} | '
                             f'{met_text(ratio.met)} |')
        if fig.error:
            lines.append(f'| {fig.number}. {fig.title} | not measured | - | - | '
                         f'**missed** ({fig.error}) |')
    for fig in figures:
        lines += ['', f'## {fig.number}. {fig.title}', '', fig.what, '']
        if fig.error:
            lines += [f'**Not measured:** {fig.error}', '']
        if fig.measures:
            lines += ['| measure | unit | min | median | max | n |', '|---|---|---|---|---|---|']
            for m in fig.measures:
                label = m.label + (f' ({m.note})' if m.note else '')
                lines.append(f'| {cell(label)} | {m.unit} | {fmt(m.minimum)} | {fmt(m.median)} | '
                             f'{fmt(m.maximum)} | {len(m.samples)} |')
            lines.append('')
        if fig.ratios:
            lines += ['| ratio | value | paired repeats (min .. max) | target | met |',
                      '|---|---|---|---|---|']
            for r in fig.ratios:
                spread = f'{fmt(r.spread[0])} .. {fmt(r.spread[1])}' if r.spread else '-'
                lines.append(f'| {cell(r.label)} | {fmt(r.value)} {r.unit} | {spread} | '
                             f'{cell(r.target or "-")} | {met_text(r.met)} |')
            lines.append('')
        for note in fig.notes:
            lines.append(f'- {note}')
        lines.append(f'- Took {fig.seconds:.0f} s.')
    lines.append('')
    return '\n'.join(lines)
