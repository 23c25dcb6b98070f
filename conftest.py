"""Test session isolation for DDS (REFERENCE §3), and the ``graph`` marker.

Each pytest session gets its own ROS_DOMAIN_ID (each xdist worker one of its
own), and discovery stays on localhost, so parallel sessions on one machine
never see each other's nodes.

Every test that starts nodes as processes or talks DDS (it uses the
``nodes`` or ``probe`` fixture, or their module-scoped twins ``module_nodes``
and ``module_probe``, which tests that share one graph use) is marked
``graph`` here, so no such test can miss the marker: ``./balbot test -m "not
graph"`` is the fast unit subset, which starts no DDS process.
"""

import os

os.environ.setdefault('ROS_DOMAIN_ID', str(10 + os.getpid() % 90))
# Under pytest-xdist (./balbot test runs the unit tests on two workers) each worker inherits the session's
# domain: some unit tests make rclpy nodes in-process, so each worker moves to a domain of its own.
if os.environ.get('PYTEST_XDIST_WORKER', '').startswith('gw'):
    _worker = int(os.environ['PYTEST_XDIST_WORKER'][2:])
    os.environ['ROS_DOMAIN_ID'] = str(10 + (int(os.environ['ROS_DOMAIN_ID']) - 10 + 1 + _worker) % 90)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('PYTHONUNBUFFERED', '1')

import pytest  # noqa: E402

GRAPH_FIXTURES = {'nodes', 'probe', 'module_nodes', 'module_probe'}


def pytest_configure(config):
    config.addinivalue_line('markers', 'graph: starts nodes as separate processes over DDS (slow; not the unit subset)')


def pytest_collection_modifyitems(items):
    for item in items:
        if GRAPH_FIXTURES & set(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.graph)


def _probe(name):
    from harness import Probe

    probe = Probe(name)
    yield probe
    probe.close()


def _nodes():
    from harness import NodeProcess

    started = []

    def start(module, **kwargs):
        process = NodeProcess(module, **kwargs)
        started.append(process)
        return process

    yield start
    for process in started:
        if process.alive():
            process.stop()


@pytest.fixture
def probe():
    """A test-side rclpy node (see :class:`harness.Probe`)."""
    yield from _probe('test_probe')


@pytest.fixture
def nodes():
    """Start nodes with ``nodes(module, ...)``; all are stopped at teardown."""
    yield from _nodes()


@pytest.fixture(scope='module')
def module_probe():
    """A probe for the tests of one module that share a graph (each leaves it as it found it)."""
    yield from _probe('module_probe')


@pytest.fixture(scope='module')
def module_nodes():
    """``nodes`` for a graph the tests of one module share; stopped after the module's last test."""
    yield from _nodes()
