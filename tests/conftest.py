"""Test session isolation for DDS, per REFERENCE §3.

Each pytest session gets its own ROS_DOMAIN_ID, and discovery stays on
localhost, so parallel sessions on one machine never see each other's nodes.
"""

import os

os.environ.setdefault('ROS_DOMAIN_ID', str(10 + os.getpid() % 90))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('PYTHONUNBUFFERED', '1')

import pytest  # noqa: E402


@pytest.fixture
def probe():
    """A test-side rclpy node (see :class:`harness.Probe`)."""
    from harness import Probe

    probe = Probe()
    yield probe
    probe.close()


@pytest.fixture
def nodes():
    """Start nodes with ``nodes(module, ...)``; all are stopped at teardown."""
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
