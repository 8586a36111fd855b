"""The publication rate rule, without ROS: a clock the test moves, a list of publications."""
from __future__ import annotations

import subprocess
import sys

import pytest

from andor_planner.ros.coalescer import Coalescer


class Clock:
    """Time that passes only when the test says so."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock() -> Clock:
    return Clock()


def coalescer(clock: Clock, period: float) -> tuple[Coalescer, list[float]]:
    published: list[float] = []
    return Coalescer(period, lambda: published.append(clock.now), clock), published


def test_a_lone_change_is_published_at_once(clock):
    out, published = coalescer(clock, 0.5)
    out.changed()
    assert published == [100.0] and not out.pending and out.due_in() is None


def test_a_burst_costs_one_publication_at_the_end_of_the_period(clock):
    out, published = coalescer(clock, 0.5)
    out.changed()
    for step in range(10):
        clock.now += 0.01
        out.changed()
    assert published == [100.0] and out.pending
    assert out.due_in() == pytest.approx(0.5 - 0.1)
    out.publish_if_due()                     # not yet: nothing goes out
    assert published == [100.0]
    clock.now = 100.5
    assert out.due_in() == pytest.approx(0.0)
    out.publish_if_due()
    assert published == [100.0, 100.5] and not out.pending


def test_a_change_after_a_quiet_period_goes_out_at_once(clock):
    out, published = coalescer(clock, 0.5)
    out.changed()
    clock.now += 0.5
    out.changed()
    clock.now += 2.0
    out.changed()
    assert published == [100.0, 100.5, 102.5]


def test_a_new_period_starts_at_the_pending_publication(clock):
    out, published = coalescer(clock, 0.5)
    out.changed()
    clock.now += 0.1
    out.changed()
    clock.now += 0.7                         # the worker was late: published at 100.8
    out.publish_if_due()
    clock.now += 0.1
    out.changed()                            # 0.1 after the last publication: pending
    assert published == [100.0, 100.8] and out.pending
    assert out.due_in() == pytest.approx(0.4)


def test_period_zero_publishes_every_change(clock):
    out, published = coalescer(clock, 0.0)
    for _ in range(3):
        out.changed()
    assert published == [100.0] * 3


def test_flush_publishes_now_whatever_is_pending(clock):
    out, published = coalescer(clock, 10.0)
    out.changed()
    out.changed()
    out.flush()
    assert published == [100.0, 100.0] and not out.pending
    out.changed()
    assert out.pending and out.due_in() == pytest.approx(10.0)


def test_a_shorter_period_set_at_run_time_applies_to_the_pending_change(clock):
    out, published = coalescer(clock, 10.0)
    out.changed()
    clock.now += 1.0
    out.changed()
    out.period = 0.5                         # the publish_period parameter changed
    assert out.due_in() <= 0
    out.publish_if_due()
    assert published == [100.0, 101.0]


def test_the_coalescer_loads_without_ros():
    code = ('import sys, andor_planner.ros.coalescer; '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "std_msgs")))')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == '[]', result.stdout
