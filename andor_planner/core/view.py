"""A read-only view of a run: what documents, pictures, plans and clients may ask of it.

`PlannerView` is what every reader of the state takes (documents.py, dot.py, plan.py,
allocation.py, session.py's callers): it answers questions and changes nothing. The
`Planner` is a view that can also take reports.
"""
from __future__ import annotations

import bisect
from typing import Iterable, Optional, TYPE_CHECKING

from .agents import AgentConfig
from .allocation import assign
from .costs import CostModel
from .explain import why_unreachable
from .graph import TaskGraph
from .items import HYPERARC, INF, Item, NODE, Number, PlanStep, slot_setters, Status
from .plan import least_cost_plan
from .protocol import ProtocolState

if TYPE_CHECKING:   # pragma: no cover
    from .graph_file import Cost


_SOLVED = int(Status.SOLVED)    # a plain int compares faster than the IntEnum

#: Above this share of changed items (plus a few) `feasible` builds a list afresh rather
#: than patching the one it kept.
PATCH_SHARE = 4

Offer = tuple[Item, Optional[Number]]


class _Items(dict):
    """The `Item` of each node (or arc) by id, made when first asked for: most items of a
    large graph are never offered, and making them all would be a good part of loading."""

    __slots__ = ('_kind', '_records', '_instances')

    def __init__(self, kind: str, records, instances):
        super().__init__()
        self._kind, self._records, self._instances = kind, records, instances

    def __missing__(self, i: int) -> Item:
        record = self._records[i]
        # Item(kind, i, scope, name), through its slots (items.slot_setters): a run offers
        # nearly every item once, and the dataclass's __init__ was 3 % of a Kitchen run.
        item = _new_item(Item)
        _set_kind(item, self._kind)
        _set_id(item, i)
        _set_scope(item, self._instances[record.instance].scope)
        _set_name(item, record.name)
        self[i] = item
        return item


_new_item = object.__new__
_set_kind, _set_id, _set_scope, _set_name = slot_setters(Item)


class PlannerView:
    """Queries on the state of one run of a loaded task graph."""

    graph: TaskGraph
    agents: AgentConfig
    #: The agent of every hyper-arc, by id.
    arc_agent: tuple[str, ...]
    _state: ProtocolState
    _costs: CostModel
    _revision: int = 0
    _accepted: int = 0

    def _init_view(self, graph: TaskGraph, agents: AgentConfig, state: ProtocolState,
                   costs: CostModel) -> None:
        self.graph = graph
        self.agents = agents
        self._state = state
        self._costs = costs
        self.arc_agent = state.arc_agent
        # Read before every report (clients loop while not solved and not dead end); the
        # protocol refills its status list in place.
        self._status, self._root = state.status, graph.root
        self._node_items = _Items(NODE, graph.nodes, graph.instances)
        self._arc_items = _Items(HYPERARC, graph.arcs, graph.instances)
        self._plan_cache: tuple[int, list[PlanStep]] = (-1, [])
        self._frame_cache: tuple[int, dict] = (-1, {})
        self._probe_cache: tuple[int, list[str], bool] = (-1, [], False)
        self._forget_offers()

    def _forget_offers(self) -> None:
        """Drop the kept list of offers (after a reset: everything changed)."""
        # The offered items with their costs, in `feasible` order, patched from what
        # changed since the last call: reading a large offered set then allocates almost
        # nothing (a fresh list per call of thousands of tuples fills the garbage
        # collector's old generation and triggers full collections every few reports).
        # Per kind: the protocol's offered ids and the ids whose offer started or stopped,
        # the cost model's ids whose regret changed, how to make an item, its regrets,
        # whether it is offered (by id); then the kept ids and offers (the protocol and the cost
        # model refill their containers in place, never replace them).
        state, costs = self._state, self._costs
        self._offer_kinds: tuple[tuple, tuple] = (
            (state.offered_nodes, state.toggled_nodes, costs.touched_nodes, self._node_items,
             costs.regret, state.node_on, [], []),
            (state.offered_arcs, state.toggled_arcs, costs.touched_arcs, self._arc_items,
             costs.arc_regret, state.arc_on, [], []))
        self._offers_root: Optional[Number] = None

    # ------------------------------------------------------------------------------------
    # the run as a whole
    @property
    def revision(self) -> int:
        """Increases with every change of state (accepted report, undo, reset), never goes
        back (clients compare it to see whether anything changed, across resets too)."""
        return self._revision

    @property
    def accepted_count(self) -> int:
        """Reports accepted (and not taken back) since the start of this run."""
        return self._accepted

    @property
    def auto_solve_parents(self) -> bool:
        return self._state.auto_solve_parents

    @property
    def lower_leaves(self) -> str:
        return str(self._state.lower_leaves)

    @property
    def solved(self) -> bool:
        return self._status[self._root] == _SOLVED

    @property
    def dead_end(self) -> bool:
        """The root can no longer be solved."""
        return self._status[self._root] != _SOLVED and self._costs.remaining == INF

    @property
    def remaining_cost(self) -> Optional['Cost']:
        """Least cost of a complete remaining solution (None: none is left)."""
        value = self._costs.remaining
        return None if value == INF else value

    def dead_end_reason(self) -> Optional[str]:
        """Why the root can no longer be solved (None when it can)."""
        if not self.dead_end:
            return None
        return why_unreachable(self, self.graph.root)

    def dead_end_if_available(self, agents: Iterable[str]) -> bool:
        """Whether the run would still be at a dead end if these agents were available.

        Asked of the cost model itself: the agents are marked available, the costs follow,
        and both are put back as they were (no revision, nothing logged; the offered items
        and costs read afterwards are those of the real state). Only a reader that holds
        the planner, as every reader does, may ask.
        """
        state, costs = self._state, self._costs
        saved = dict(state.unavailable)
        back = [agent for agent in agents if agent in saved]
        if not back:
            return self.dead_end
        # Asked once per state (every document of a revision asks): the cost model's
        # version names the state, and after the probe it is two on.
        version, asked, answer = self._probe_cache
        if version == costs.version and asked == back:
            return answer
        answer = self._probe(back, saved)
        self._probe_cache = (costs.version, back, answer)
        return answer

    def _probe(self, back: list[str], saved: dict[str, str]) -> bool:
        state, costs = self._state, self._costs
        for agent in back:
            state.set_available(agent, True)
        costs.update(*state.take_changes())
        try:
            return self.dead_end
        finally:
            for agent in back:
                state.set_available(agent, False, saved[agent])
            costs.update(*state.take_changes())
            # The same order as before, for whoever lists them.
            state.unavailable.clear()
            state.unavailable.update(saved)

    # ------------------------------------------------------------------------------------
    # items
    def node_item(self, n: int) -> Item:
        return self._node_items[n]

    def arc_item(self, a: int) -> Item:
        return self._arc_items[a]

    def node_status(self, n: int) -> Status:
        return Status(self._state.status[n])

    def consumer(self, n: int) -> Optional[int]:
        """The solved arc that consumed node n, or None."""
        by = self._state.consumed_by[n]
        return None if by < 0 else by

    def arc_solved(self, a: int) -> bool:
        return self._state.arc_solved[a]

    def arc_blocked(self, a: int) -> Optional[tuple[int, int]]:
        """(child, consuming arc) when another arc consumed a child of a, else None."""
        return self._state.consumer_of_child(a) if self._state.blocked[a] else None

    def arc_failures(self, a: int) -> int:
        """How many times arc a was reported failed in this run."""
        return self._state.failures[a]

    def arc_failed_out(self, a: int) -> Optional[tuple[str, str]]:
        """(agent, reason) of the last failure when failures block arc a, else None."""
        return self._state.last_failure[a] if self._state.failed_out(a) else None

    def failed_arc_ids(self) -> list[int]:
        """Arcs blocked by failures (not solved), in file order."""
        return self._state.failed_arc_ids()

    @property
    def failures_to_block(self) -> int:
        return self._state.failures_to_block

    @property
    def unavailable_agents(self) -> dict[str, str]:
        """Agent -> reason, for the agents marked unavailable (a copy)."""
        return dict(self._state.unavailable)

    def agent_available(self, agent: str) -> bool:
        return agent not in self._state.unavailable

    def instance_active(self, inst: int) -> bool:
        """A lower instance is active while its upper arc is feasible and unsolved."""
        return self._state.instance_active(inst)

    def node_offered(self, n: int) -> bool:
        return self._state.node_offered(n)

    def arc_offered(self, a: int) -> bool:
        return self._state.arc_offered(a)

    def feasible_node_ids(self) -> list[int]:
        return self._state.feasible_node_ids()

    def feasible_arc_ids(self) -> list[int]:
        return self._state.feasible_arc_ids()

    def is_refined(self, a: int) -> bool:
        return self._state.refined[a]

    def is_free_lower_leaf(self, n: int) -> bool:
        """A lower leaf solved on activation (``lower_leaves: auto``): never reported."""
        return self._state.lower_leaves == 'auto' and n in self._state.lower_leaves_set

    # ------------------------------------------------------------------------------------
    # costs
    def node_cost(self, n: int) -> Optional[Number]:
        """Least remaining cost of a complete solution that needs node n (None: none)."""
        value = self._costs.node_cost(n)
        return None if value == INF else value

    def arc_cost(self, a: int) -> Optional[Number]:
        """Least remaining cost of a complete solution that uses arc a (None: none)."""
        value = self._costs.arc_cost(a)
        return None if value == INF else value

    def below(self, n: int) -> Number:
        """Least cost still to pay to have node n solved (INF: it cannot be any more)."""
        return self._costs.node_below(n)

    def arc_below(self, a: int) -> Number:
        """Least cost still to pay to run arc a (INF: it cannot run any more)."""
        return self._costs.arc_below(a)

    def node_own_cost(self, n: int) -> 'Cost':
        return self._costs.node_own[n]

    def arc_own_cost(self, a: int) -> 'Cost':
        """The arc's own cost (0 for a refined arc: its lower graph carries the cost)."""
        return self._costs.arc_own[a]

    def arc_inputs(self, a: int) -> tuple[int, ...]:
        """The nodes an arc's cost depends on: its children and, refined, its lower root."""
        return self._costs.inputs[a]

    def best_producer(self, n: int) -> int:
        """The producing arc of n that the least-cost solution uses (file order on ties)."""
        return self._costs.best_producer(n, self._frames())

    def _frames(self) -> dict:
        """below of chain nodes, as far as asked for, until the costs change."""
        version = self._costs.version
        if self._frame_cache[0] != version:
            self._frame_cache = (version, {})
        return self._frame_cache[1]

    def feasible(self) -> list[Offer]:
        """Offered items with their costs: nodes first, then arcs, each in file order."""
        root = self._costs.remaining
        # A new remaining cost changes every offer's cost: then rebuild, else patch.
        rebuild = root != self._offers_root
        self._offers_root = root
        nodes, arcs = self._offer_kinds
        return self._offers(nodes, root, rebuild) + self._offers(arcs, root, rebuild)

    @staticmethod
    def _offers(kind: tuple, root: Number, rebuild: bool) -> list[Offer]:
        """The kept offers of one kind (nodes or arcs), brought up to date."""
        offered, toggled, touched, items, regret, on, ids, offers = kind
        if rebuild or len(toggled) + len(touched) >= len(offered) // PATCH_SHARE + 8:
            ids[:] = offered
            if root == INF:
                offers[:] = [(items[i], None) for i in offered]
            else:
                offers[:] = [(items[i], None if regret[i] == INF else root + regret[i])
                             for i in offered]
        elif toggled or touched:
            # (Often one of the two is empty: no union made then.)
            for i in (toggled | touched if toggled and touched else toggled or touched):
                at = bisect.bisect_left(ids, i)
                here = at < len(ids) and ids[at] == i
                if on[i]:
                    r = regret[i]
                    offer = (items[i], None if r == INF or root == INF else root + r)
                    if here:
                        offers[at] = offer
                    else:
                        ids.insert(at, i)
                        offers.insert(at, offer)
                elif here:
                    del ids[at]
                    del offers[at]
        else:
            return offers
        toggled.clear()
        touched.clear()
        return offers

    # ------------------------------------------------------------------------------------
    # plan and assignments
    def plan(self) -> list[PlanStep]:
        """The least-cost remaining solution, children before parents (a fresh list; the
        computation is cached until the state changes)."""
        if self._plan_cache[0] != self.revision:
            frames = self._frames()
            if not frames:      # the plan reads most chain nodes: all at once, in O(chains)
                frames.update(self._costs.frame_values())
            self._plan_cache = (self.revision, least_cost_plan(self))
        return list(self._plan_cache[1])

    def assignments(self) -> dict[str, Optional[int]]:
        """For each agent the arc it should do now (see `allocation.assign`)."""
        return assign(self)
