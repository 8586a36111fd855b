"""The planner: one run of a loaded task graph, reports in, feasible items and costs out.

It composes the parts, each in its own module: the protocol state (`protocol`), the cost
model (`costs`), name resolution (`names`); and, as a `PlannerView`, it answers every query
(feasible set, plan, assignments, dead-end reason). A report is resolved, checked, applied
to the protocol state with every change logged, and the costs are updated incrementally;
undo replays the log backwards. Rejected reports change nothing.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Optional

from .agents import AgentConfig
from .costs import CostModel
from .graph import collector_paused, TaskGraph
from .items import (FEASIBLE, HYPERARC, INF, Item, ItemKind, LOWER_LEAVES_MODES, NODE, OPEN,
                    PlanStep, SOLVED)
from .names import NameResolver
from .outcomes import Outcome, Rejection, RejectionCode as Code
from .protocol import ProtocolState
from .refusals import why_not_failable, why_rejected
from .view import PlannerView

__all__ = ['Planner', 'Item', 'ItemKind', 'NODE', 'HYPERARC', 'OPEN', 'FEASIBLE', 'SOLVED',
           'INF', 'LOWER_LEAVES_MODES', 'PlanStep', 'Outcome', 'FAILED', 'AVAILABILITY']


_new_outcome = tuple.__new__
assert Outcome._fields[6:] == ("effects", "code"), "report() makes outcomes field by field"

#: The actions of a failure report and of an availability change (in outcomes, events and
#: the journal).
FAILED = 'failed'
AVAILABILITY = 'availability'


def _unknown_agent(agent: str, agents: AgentConfig) -> Rejection:
    return Rejection(Code.UNKNOWN_AGENT, f'unknown agent {agent!r}; agents are '
                     + ', '.join(agents.agents))


@dataclass(slots=True)
class _Accepted:
    """One accepted report: what it was and how to take it back."""

    kind: str            # a report kind, or FAILED
    scope: str
    name: str
    agent: Optional[str]
    log: list = field(default_factory=list)


class Planner(PlannerView):
    """Tracks one run of a loaded task graph: reports in, feasible items and costs out."""

    def __init__(self, graph: TaskGraph, agents: Optional[AgentConfig] = None, *,
                 auto_solve_parents: bool = False, lower_leaves: str = 'auto',
                 failures_to_block: int = 1, first_revision: int = 1,
                 unavailable: Optional[dict[str, str]] = None):
        """`failures_to_block`: failures after which an arc is blocked (1: the first).
        `first_revision`: the revision of the initial state (a planner that replaces
        another, after a graph switch, starts above the old one's). `unavailable`: agents
        away from the start (agent -> reason; unknown names are ignored)."""
        if lower_leaves not in LOWER_LEAVES_MODES:
            raise ValueError(f'lower_leaves must be one of {LOWER_LEAVES_MODES}, '
                             f'not {lower_leaves!r}')
        agents = agents or AgentConfig()
        with collector_paused():     # like loading: many long-lived objects, no cycles
            arc_agent = agents.agents_of_arcs(graph)
            state = ProtocolState(graph, arc_agent, auto_solve_parents=auto_solve_parents,
                                  lower_leaves=lower_leaves,
                                  failures_to_block=failures_to_block,
                                  unavailable={agent: why for agent, why
                                               in (unavailable or {}).items()
                                               if agent in agents.agents})
            costs = CostModel(graph, state, lower_leaves)
            self._init_view(graph, agents, state, costs)
            self._names = NameResolver(graph)
            self.history: list[_Accepted] = []
            self._revision = first_revision - 1
            self._start_run()        # (the protocol state starts reset: not twice)

    def start_at_revision(self, revision: int) -> None:
        """Number the initial state `revision`: a planner built ahead of a graph switch
        (while the one it replaces went on counting) counts on from that one's."""
        if self.history:
            raise ValueError('only a planner that has accepted nothing can be renumbered')
        self._revision = revision
        self._plan_cache = (-1, [])

    def reset(self) -> None:
        """Back to the initial state: leaves of the top graph feasible, nothing solved."""
        self._state.reset()
        self._start_run()

    def _start_run(self) -> None:
        """Everything but the protocol state back to the start of a run (the state is)."""
        self._costs.recompute_all()
        self._forget_offers()
        self.history = []
        self._accepted = 0
        self._revision += 1

    # ------------------------------------------------------------------------------------
    def resolve(self, kind: str, name: str, scope: Optional[str] = None
                ) -> int | Rejection:
        """The id of the item a report means, or the rejection saying why there is none."""
        offered = self.node_offered if kind == NODE else self.arc_offered
        return self._names.resolve(kind, name, scope, offered)

    def report(self, kind: str, name: str, scope: Optional[str] = None,
               agent: Optional[str] = None) -> Outcome:
        """Apply one report. Rejected reports change nothing."""
        if kind not in (NODE, HYPERARC):
            return Outcome.rejected(str(kind), name, scope, Rejection(
                Code.UNKNOWN_KIND, f'unknown report kind {kind!r}; a report names a node '
                'or a hyperarc'))
        if type(kind) is not ItemKind:
            kind = ItemKind(kind)
        if agent is not None and agent not in self.agents.agents:
            return Outcome.rejected(kind, name, scope, _unknown_agent(agent, self.agents),
                                    agent)
        g = self.graph
        is_node = kind == NODE
        # A scoped name that exists is the common case (clients echo what was offered).
        found = None if scope is None else (
            g.node_index if is_node else g.arc_index).get((scope, name))
        if found is None:
            found = self.resolve(kind, name, scope)
            if isinstance(found, Rejection):
                return Outcome.rejected(kind, name, scope, found, agent)
            scope = g.scope_of_node(found) if is_node else g.scope_of_arc(found)
        state = self._state
        rejection = why_rejected(state, kind, found)
        if rejection is not None:
            return Outcome.rejected(kind, name, scope, rejection, agent)
        record = _Accepted(kind, scope, name, agent)
        state.log = record.log
        if is_node:
            state.solve_node(found)
        else:
            state.solve_arc(found)
        nodes, arcs = state.take_changes()
        self._costs.update(nodes, arcs)
        self._accepted += 1
        self._revision += 1
        self.history.append(record)
        effects = ()
        if state.effects:
            effects = tuple(state.effects)
            state.effects = []
        state.log = []
        reason = 'accepted'
        if not is_node and agent is not None and agent != self.arc_agent[found]:
            reason = f'accepted (done by {agent}, planned for {self.arc_agent[found]})'
        # Outcome(True, kind, name, scope, reason, agent, effects), without the named
        # tuple's Python-level __new__ (every report makes one).
        return _new_outcome(Outcome, (True, kind, name, scope, reason, agent, effects, None))

    def report_failure(self, name: str, scope: Optional[str] = None,
                       agent: Optional[str] = None, reason: str = '') -> Outcome:
        """An agent tried hyper-arc `name` and could not do it. Only an offered arc can
        fail; once it has failed `failures_to_block` times it is blocked: no longer offered,
        and every solution through it costs infinity, so the plan moves to the best
        remaining alternative. Its children are not consumed. Undo takes it back."""
        if agent is not None and agent not in self.agents.agents:
            return Outcome.rejected(FAILED, name, scope, _unknown_agent(agent, self.agents),
                                    agent)
        found = self.resolve(HYPERARC, name, scope)
        if isinstance(found, Rejection):
            return Outcome.rejected(FAILED, name, scope, found, agent)
        item = self.arc_item(found)
        rejection = why_not_failable(self._state, found)
        if rejection is not None:
            return Outcome.rejected(FAILED, name, item.scope, rejection, agent)
        who = agent or self.arc_agent[found]
        record = _Accepted(FAILED, item.scope, name, who)
        state = self._state
        state.log, state.effects = record.log, []
        state.fail_arc(found, who, reason)
        self._costs.update(*state.take_changes())
        self._revision += 1
        self.history.append(record)
        state.log, state.effects = [], []
        blocked = state.failed_out(found)
        text = (f'{name} failed ({who}' + (f': {reason}' if reason else '') + ')'
                + ('; it is blocked, the plan moves to the best alternative' if blocked
                   else f'; {state.failures[found]} of {state.failures_to_block} failures '
                   'before it is blocked'))
        effects = ()
        if self.dead_end:
            effects = ('dead end: ' + (self.dead_end_reason() or ''),)
        return Outcome(True, FAILED, name, item.scope, text, who, effects)

    def set_availability(self, agent: str, available: bool, reason: str = '') -> Outcome:
        """Mark an agent available or not. The arcs of an unavailable agent are not
        assigned and every solution through them costs infinity; they stay reportable (an
        agent who does one anyway is followed). Kept across reset; undo does not change
        it. Marking an agent as it already is changes nothing but the revision (every
        accepted change of the cell is one revision, so events can be ordered by it)."""
        if agent not in self.agents.agents:
            return Outcome.rejected(AVAILABILITY, agent, None,
                                    _unknown_agent(agent, self.agents), agent)
        changed = self._state.set_available(agent, available, reason)
        word = 'available' if available else 'unavailable'
        self._revision += 1
        if not changed:
            return Outcome(True, AVAILABILITY, agent, None, f'{agent} is already {word}',
                           agent)
        self._costs.update(*self._state.take_changes())
        text = f'{agent} is {word}' + (f' ({reason})' if reason else '')
        effects = ()
        if self.dead_end:
            effects = ('dead end: ' + (self.dead_end_reason() or ''),)
        return Outcome(True, AVAILABILITY, agent, None, text, agent, effects)

    def report_many(self, items: Iterable[tuple]) -> list[Outcome]:
        """Apply reports in order, each to the state the previous one left."""
        return [self.report(*item) for item in items]

    def undo(self, withdraw: bool = False) -> Outcome:
        """Take back the last accepted report. With `withdraw`, the report was never made
        known (its journal entry could not be written): the revision goes back too, so a
        refused report leaves no trace at all."""
        if not self.history:
            return Outcome.rejected('undo', '', None, Rejection(
                Code.NOTHING_TO_UNDO, 'nothing to undo: no report was accepted since the '
                'start or the last reset'))
        record = self.history.pop()
        self._state.revert(record.log)
        self._costs.update(*self._state.take_changes())
        if record.kind != FAILED:      # a failure is no step done
            self._accepted -= 1
        if withdraw:
            self._revision -= 1
            self._plan_cache = (-1, [])     # it may hold the withdrawn revision's plan
        else:
            self._revision += 1
        return Outcome(True, 'undo', record.name, record.scope,
                       f'took back the report of {record.kind} {record.name}')
