"""What the planner node says in its log about the run, beside its errors: the graph it
starts on, where start-up went, news of the task (solved, a dead end) and rejected reports,
at a rate a flood of junk cannot turn into a flood of log lines.

No ROS here: the node hands these the logger's methods; the clock is injectable.
"""
from __future__ import annotations

import os
import time
from typing import Callable, Optional, TYPE_CHECKING

from ..core.agents import AgentConfig
from ..core.documents import scoped_name
from ..core.graph import TaskGraph
from ..core.outcomes import Outcome
from ..core.planner import Planner

if TYPE_CHECKING:       # parameters.py brings ROS message types in: not needed at run time
    from .parameters import LoadedGraph

#: Rejections logged one by one in a second; beyond this they are counted (all are on
#: ~/events).
REJECTIONS_LOGGED_PER_SECOND = 20
#: Offered items the start-up log names; a big graph offers thousands at once.
OFFERED_LOGGED = 10

Log = Callable[[str], None]


def start_lines(loaded: 'LoadedGraph', agents: AgentConfig, planner: Planner) -> list[str]:
    """The graph a run starts on, its size and agents, and what is offered first."""
    g = loaded.graph
    feasible = list(planner.feasible())
    offered = ', '.join(f'{item.kind} {scoped_name(item)} (cost {cost})'
                        for item, cost in feasible[:OFFERED_LOGGED]) or 'nothing'
    if len(feasible) > OFFERED_LOGGED:
        offered += f' and {len(feasible) - OFFERED_LOGGED} more'
    state = 'solved' if planner.solved else (
        f'dead end: {planner.dead_end_reason()}' if planner.dead_end
        else f'remaining cost {planner.remaining_cost}')
    return [f'graph {loaded.path} ({loaded.origin})',
            f'loaded {g.top.scope}: {len(g.instances)} graph instance(s), {len(g.nodes)} '
            f'nodes, {len(g.arcs)} hyper-arcs, depth {g.depth}; agents '
            + ', '.join(agents.agents),
            f'offered first: {offered}; {state}']


def graph_warnings(graph: TaskGraph, agents: AgentConfig) -> list[str]:
    """What is odd about a graph a run loads: the loader's warnings, and assignments of
    the agents file that name no hyper-arc of it."""
    return [str(warning) for warning in graph.warnings] + [
        f'agents: "{key}" assigns no hyper-arc of this graph'
        for key in agents.unknown_assignments(graph)]


def ready_line(started: float, loaded: float, opened: float,
               now: Optional[float] = None) -> str:
    """Where start-up went (monotonic times): on a big graph it takes seconds, and they
    are the loader's, the planner's or the node's."""
    now = time.monotonic() if now is None else now
    age = process_age()
    return (f'ready: first state published {now - started:.2f} s after the node was created '
            f'(graph loaded in {loaded - started:.2f} s, planner state {opened - loaded:.2f} '
            f's, endpoints and first publication {now - opened:.2f} s)'
            + ('' if age is None else f', {age:.2f} s after the process started'))


def process_age() -> Optional[float]:
    """Seconds since this process started (Linux; None elsewhere)."""
    try:
        with open('/proc/self/stat', encoding='ascii') as stream:
            started = int(stream.read().rsplit(')', 1)[1].split()[19])
        return time.clock_gettime(time.CLOCK_BOOTTIME) - started / os.sysconf('SC_CLK_TCK')
    except (OSError, ValueError, IndexError, AttributeError):
        return None


class ProgressLog:
    """Says when the task becomes solved, or a dead end: once each time it becomes so,
    however many reports or publications follow. A run that starts solved (resumed from
    its journal) is not news."""

    def __init__(self, planner: Planner, info: Log, warn: Log):
        self._info, self._warn = info, warn
        self._was_solved, self._was_dead_end = planner.solved, planner.dead_end

    def update(self, planner: Planner) -> None:
        """Log what became true since the last call."""
        solved, dead_end = planner.solved, planner.dead_end
        if solved and not self._was_solved:
            self._info(f'task solved: {planner.graph.top.scope}, '
                       f'{planner.accepted_count} report(s) accepted')
        if dead_end and not self._was_dead_end:
            self._warn(f'dead end: {planner.dead_end_reason()}')
        self._was_solved, self._was_dead_end = solved, dead_end


class RejectionLog:
    """Logs rejections one by one up to `per_second` in a clock second; the rest of that
    second are counted, in one line when the next rejection comes."""

    def __init__(self, info: Log, per_second: int = REJECTIONS_LOGGED_PER_SECOND,
                 clock: Callable[[], float] = time.monotonic):
        self._info = info
        self._per_second = per_second
        self._clock = clock
        self._second = 0
        self._in_second = 0

    def rejected(self, source: str, outcome: Outcome) -> None:
        """One rejected report (or undo, reset) from `source`."""
        second = int(self._clock())
        if second != self._second:
            skipped = self._in_second - self._per_second
            if skipped > 0:
                self._info(f'{skipped} more rejected report(s) in one second, not logged '
                           'one by one (each is on ~/events)')
            self._second, self._in_second = second, 0
        self._in_second += 1
        if self._in_second <= self._per_second:
            code = f' [{outcome.code}]' if outcome.code else ''
            self._info(f'{source}: rejected {outcome.name!r}{code}: {outcome.reason}')
