"""Set-up of the ROS tests: real rclpy over real Fast DDS, kept inside this process.

The environment is set here, before any context is initialised: discovery OFF for in-process
tests (nothing leaves the process) and a ROS domain of this test process's own, so two test
runs on one machine never hear each other. Subprocess tests get LOCALHOST and a domain each
(see ros_harness.subprocess_domain). The helpers themselves are in ros_harness.py.

rclpy and the harness are imported by the fixtures, not here: the modules of this folder
that need no ROS run in the fast tier, which loads no rclpy (docs/testing.md).
"""
from __future__ import annotations

import os
import sys
import tempfile
from typing import Iterator, TYPE_CHECKING

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
IN_PROCESS_DOMAIN = 1 + os.getpid() % 100
os.environ['ROS_DOMAIN_ID'] = str(IN_PROCESS_DOMAIN)
os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='andor_ros_log_'))

import pytest  # noqa: E402

if TYPE_CHECKING:
    from rclpy.context import Context
    from ros_harness import PlannerUnderTest

#: The session's exit status, kept for pytest_unconfigure.
_EXIT_STATUS = pytest.StashKey[int]()


@pytest.fixture(scope='session')
def ros_context() -> Iterator[Context]:
    """One rclpy context for all in-process tests (discovery OFF, our own domain)."""
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def ros(ros_context) -> Iterator[PlannerUnderTest]:
    """Start planner nodes and probes for one test; all are destroyed after it."""
    from ros_harness import PlannerUnderTest
    under_test = PlannerUnderTest(ros_context)
    yield under_test
    under_test.close()


def pytest_sessionfinish(session, exitstatus) -> None:
    """Keep the exit status for pytest_unconfigure."""
    session.config.stash[_EXIT_STATUS] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config) -> None:
    """End the process here, results written, if it keeps DDS participants that met a
    SIGKILLed process (ros_harness.LocalhostRos.close says why): the destructors that run
    when Python exits would delete them."""
    harness = sys.modules.get('ros_harness')     # not loaded: no participant was made
    if harness is not None and harness.kept_participants():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(config.stash.get(_EXIT_STATUS, 1))
