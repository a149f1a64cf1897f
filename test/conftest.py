"""Shared test set-up: deterministic hypothesis, an isolated DDS domain, the ament index."""

import os
import random

from hypothesis import settings
import pytest

# Derandomized: CI and developers see the same examples; no deadline on a shared 2-core box.
settings.register_profile('robotics2', derandomize=True, deadline=None, max_examples=100)
settings.load_profile('robotics2')


def _isolate_dds():
    # Every test run talks on its own domain and only over loopback, so parallel runs (CI and
    # a developer, or two CI jobs) never hear each other.  Children inherit os.environ.
    if 'ROBOTICS2_TEST_DOMAIN_ID' not in os.environ:
        os.environ['ROBOTICS2_TEST_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
    os.environ['ROS_DOMAIN_ID'] = os.environ['ROBOTICS2_TEST_DOMAIN_ID']
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.setdefault('PYTHONUNBUFFERED', '1')
    os.environ.setdefault('MPLBACKEND', 'Agg')


_isolate_dds()


def pytest_addoption(parser):
    parser.addoption('--run-soak', action='store_true', default=False,
                     help='also run the long soak tests (minutes)')


def pytest_collection_modifyitems(config, items):
    if config.getoption('--run-soak'):
        return
    keep, deselected = [], []
    for item in items:
        (deselected if 'soak' in item.keywords else keep).append(item)
    if deselected:
        config.hook.pytest_deselected(items=deselected)
        items[:] = keep


@pytest.fixture(scope='session')
def ros():
    """Initialise rclpy once for the test process (children are separate processes)."""
    import rclpy
    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


@pytest.fixture
def namespace(request):
    """Give the test a namespace of its own, so leftovers of another test never answer."""
    safe = ''.join(c if c.isalnum() else '_' for c in request.node.name)[:60]
    return f'/t{os.getpid()}_{safe}'


@pytest.fixture
def probe(ros, namespace):
    """Test-side node in the test's namespace, spun in the background."""
    from ros_probe import Probe
    p = Probe(namespace)
    yield p
    p.close()


@pytest.fixture
def suite(tmp_path, namespace):
    """Start executables for a test; stop them with Ctrl-C and check for a clean exit."""
    from ros_probe import Suite
    s = Suite(tmp_path, namespace)
    yield s
    results = s.stop_all()
    for name, (code, log) in results.items():
        assert 'Traceback' not in log, f'{name} printed a traceback:\n{log}'
        assert code == 0, f'{name} exited {code}:\n{log}'
