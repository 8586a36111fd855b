"""The protocol state of a run: which nodes are solved, feasible or consumed, which arcs are
solved or can no longer run, which lower instances are active, and the undo log.

The rules (SPEC sections 3 and 4): at the start the leaves of the top graph are feasible. An
arc is enabled when all its children are solved and none is consumed; solving it consumes its
children (which excludes the alternatives that share them) and makes its parent feasible. A
lower instance is active while its upper arc is enabled and its parent open; its leaves stand
for the upper arc's children, and solving its root solves the upper arc.

Every change goes through `_put` / `_set_add` / `_set_discard`, which log the old value, so
taking a report back is replaying its log backwards. The nodes and arcs whose state changed
are collected in ``dirty_nodes`` / ``dirty_arcs`` for the cost model; from them, after each
change, the activity of the lower instances and the offered items (kept in file order) are
brought up to date, so that reading the offered set costs nothing like the graph's size.
Why a report cannot be accepted is read from this state by `refusals`.
"""
from __future__ import annotations

from itertools import repeat
from operator import attrgetter, is_not
from typing import Iterator, Optional

from .graph import TaskGraph
from .items import LowerLeaves, Status
from .offers import rebuild_offered, refresh_offered


# Plain ints in the hot paths (an IntEnum compares more slowly than an int).
OPEN, FEASIBLE, SOLVED = int(Status.OPEN), int(Status.FEASIBLE), int(Status.SOLVED)

# The containers an undo log entry can name (`ProtocolState._logged`); sets come last.
(_STATUS, _CONSUMED, _ARC_SOLVED, _PENDING, _BLOCKED, _FAILURES, _LAST_FAILURE,
 _FEASIBLE_SET, _ENABLED_SET) = range(9)
_NODE_CODES = frozenset((_STATUS, _CONSUMED, _FEASIBLE_SET))


class ProtocolState:
    """The mutable protocol state of one run (costs live in `costs.CostModel`).

    Its derived part, what is offered (``active``, ``offered_nodes``, ``offered_arcs``,
    ``node_on``, ``arc_on``, ``toggled_nodes``, ``toggled_arcs``), is kept by `offers`."""

    def __init__(self, graph: TaskGraph, arc_agent: tuple[str, ...], *,
                 auto_solve_parents: bool, lower_leaves: str, failures_to_block: int = 1,
                 unavailable: Optional[dict[str, str]] = None):
        g = self.graph = graph
        self._root = g.root
        self.auto_solve_parents = auto_solve_parents
        self.lower_leaves = LowerLeaves(lower_leaves)
        if failures_to_block < 1:
            raise ValueError('failures_to_block must be at least 1')
        #: An arc that failed this many times is blocked (not offered, costs infinity).
        self.failures_to_block = failures_to_block
        self.arc_agent = arc_agent
        # The records' fields by id, each one C-level pass over the records (a generator
        # per field costs twice as much, a good share of building a planner); the cost
        # model reads the public ones too.
        nodes, arcs = g.nodes, g.arcs
        self._lower = tuple(map(attrgetter('lower'), arcs))
        self.refined = tuple(map(is_not, self._lower, repeat(None)))
        self.arc_parents = tuple(map(attrgetter('parent'), arcs))
        self.node_instances = tuple(map(attrgetter('instance'), nodes))
        self._arc_instance = tuple(map(attrgetter('instance'), arcs))
        self.node_producers = tuple(map(attrgetter('producers'), nodes))
        self.node_users = tuple(map(attrgetter('users'), nodes))
        # A refined arc is done by whoever does its lower graph's arcs, not by its agent.
        self._arcs_of_agent: dict[str, list[int]] = {}
        for arc, agent in zip(arcs, arc_agent):
            if arc.lower is None:          # (the record's int: no new object per arc)
                self._arcs_of_agent.setdefault(agent, []).append(arc.id)
        #: Agents marked unavailable, with the reason. The cell's state, not the run's: it
        #: is kept across reset and is not part of the undo history.
        self.unavailable: dict[str, str] = dict(unavailable or {})
        #: What an arc's cost depends on: its children and, refined, its lower root.
        inputs = list(map(attrgetter('children'), arcs))
        self.upper_of_root: dict[int, int] = {}
        for inst in g.instances[1:]:       # (the refined arcs: a few per hundred)
            inputs[inst.upper_arc] += (inst.root,)
            self.upper_of_root[inst.root] = inst.upper_arc
        self.inputs: tuple[tuple[int, ...], ...] = tuple(inputs)
        #: The arcs whose cost depends on a node (the reverse of `inputs`).
        dp_users = list(self.node_users)
        for root, upper in self.upper_of_root.items():
            dp_users[root] += (upper,)
        self.dp_users: tuple[tuple[int, ...], ...] = tuple(dp_users)
        self.lower_leaves_set = frozenset(leaf for inst in g.instances[1:]
                                          for leaf in inst.leaves)
        self._upper = tuple(inst.upper_arc for inst in g.instances)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: leaves of the top graph feasible, nothing solved.

        The containers are refilled in place, so that the cost model can hold on to them.
        """
        g = self.graph
        n_nodes, n_arcs = len(g.nodes), len(g.arcs)
        refill = self._refill
        self.status: list[int] = refill('status', [OPEN] * n_nodes)
        self.consumed_by: list[int] = refill('consumed_by', [-1] * n_nodes)
        self.arc_solved: list[bool] = refill('arc_solved', [False] * n_arcs)
        self.pending: list[int] = refill('pending', [len(a.children) for a in g.arcs])
        #: How many of an arc's children other arcs consumed (>0: it can no longer run).
        self.blocked: list[int] = refill('blocked', [0] * n_arcs)
        #: Failures reported per arc, and the last one's (agent, reason).
        self.failures: list[int] = refill('failures', [0] * n_arcs)
        self.last_failure: list[Optional[tuple[str, str]]] = refill('last_failure',
                                                                    [None] * n_arcs)
        #: Derived, never logged: the arc is not solved, not blocked by a consumed child or
        #: by failures, and its agent is available. What the cost model asks.
        self.can_run: list[bool] = refill('can_run', [True] * n_arcs)
        for agent in self.unavailable:
            for a in self._arcs_of_agent.get(agent, ()):
                self.can_run[a] = False
        self.feasible_nodes: set[int] = refill('feasible_nodes', set())
        self.enabled_arcs: set[int] = refill('enabled_arcs', set())
        self._active: dict[int, bool] = {}   # instance -> active, valid until a change
        #: Failures reported in this run (arcs with a count above 0).
        self.failed_arcs: set[int] = set()
        #: The logged containers, by the code a log entry names.
        self._logged = (self.status, self.consumed_by, self.arc_solved, self.pending,
                        self.blocked, self.failures, self.last_failure, self.feasible_nodes,
                        self.enabled_arcs)
        #: The undo log of the change under way: (container code, key, old value) triples
        #: in one flat list (a report leaves one list behind for undo, not a tuple per
        #: change: on large graphs these survivors are what the garbage collector scans).
        self.log: list = []
        self.effects: list[str] = []
        self.dirty_nodes: set[int] = set()
        self.dirty_arcs: set[int] = set()
        #: Arcs that became enabled (for the offered set only).
        self.enabled_changed: set[int] = set()
        self._run(self._activate_steps(0))
        self.log, self.effects = [], []
        self.dirty_nodes, self.dirty_arcs = set(), set()
        self._spare_dirty: tuple[set[int], set[int]] = (set(), set())
        self.enabled_changed = set()
        rebuild_offered(self)

    def _refill(self, name: str, values):
        """The container `name`, created or (if it exists) given these values in place."""
        existing = getattr(self, name, None)
        if existing is None:
            return values
        if isinstance(existing, set):
            existing.clear()
            existing.update(values)
        else:
            existing[:] = values
        return existing

    def take_changes(self) -> tuple[set[int], set[int]]:
        """The nodes and arcs changed since the last call (for the cost model); brings
        the offered items up to date first. The sets returned are valid until the next
        call (two pairs of sets take turns: no new sets per report)."""
        refresh_offered(self)
        changed = self.dirty_nodes, self.dirty_arcs
        self.dirty_nodes, self.dirty_arcs = self._spare_dirty
        self.dirty_nodes.clear()
        self.dirty_arcs.clear()
        self._spare_dirty = changed
        return changed

    # ------------------------------------------------------------------------------------
    # queries
    @property
    def solved(self) -> bool:
        return self.status[self._root] == SOLVED

    def instance_active(self, inst: int) -> bool:
        """A lower instance is active while its upper arc is feasible and unsolved."""
        return self.active[inst]

    def _active_now(self, inst: int) -> bool:
        """`instance_active` in the middle of a change, before `active` is refreshed."""
        if not inst:
            return True
        known = self._active.get(inst)
        if known is not None:
            return known
        # Up the chain of upper arcs (a loop: hierarchies may be deeper than the recursion
        # limit). Every instance on the way shares the answer: it is active exactly when
        # all the upper arcs above it are enabled.
        chain = []
        active = True
        while inst:
            known = self._active.get(inst)
            if known is not None:
                active = known
                break
            chain.append(inst)
            upper = self.graph.instances[inst].upper_arc
            if not self.arc_enabled(upper):
                active = False
                break
            inst = self._arc_instance[upper]
        for seen in chain:
            self._active[seen] = active
        return active

    def arc_enabled(self, a: int) -> bool:
        return a in self.enabled_arcs and self.status[self.arc_parents[a]] == OPEN

    def node_offered(self, n: int) -> bool:
        return self.node_on[n]

    def arc_offered(self, a: int) -> bool:
        return self.arc_on[a]

    def failed_out(self, a: int) -> bool:
        """The arc failed often enough to be blocked."""
        return self.failures[a] >= self.failures_to_block

    def feasible_node_ids(self) -> list[int]:
        return list(self.offered_nodes)

    def feasible_arc_ids(self) -> list[int]:
        return list(self.offered_arcs)

    def failed_arc_ids(self) -> list[int]:
        """Arcs blocked by failures that could otherwise run now or later (not solved, no
        child consumed), in file order."""
        return sorted(a for a in self.failed_arcs
                      if self.failures[a] >= self.failures_to_block and not self.arc_solved[a])

    def consumer_of_child(self, a: int) -> tuple[int, int]:
        """(child, consuming arc) for a blocked arc: the first child another arc took."""
        c = next(c for c in self.graph.arcs[a].children if self.consumed_by[c] >= 0)
        return c, self.consumed_by[c]

    # ------------------------------------------------------------------------------------
    # changes (all logged)
    def _put(self, code: int, key: int, value) -> None:
        if code == _STATUS:   # activity depends on the upper arcs' parents
            self._active.clear()
        container = self._logged[code]
        old = container[key]
        if old != value or type(old) is not type(value):
            self.log.extend((code, key, old))
            container[key] = value

    def _set_add(self, code: int, key: int) -> None:
        container = self._logged[code]
        if key not in container:
            self._active.clear()
            self.log.extend((code, key, False))
            container.add(key)

    def _set_discard(self, code: int, key: int) -> None:
        container = self._logged[code]
        if key in container:
            self._active.clear()
            self.log.extend((code, key, True))
            container.discard(key)

    def _arc_changed(self, a: int) -> None:
        self.can_run[a] = (not self.arc_solved[a] and not self.blocked[a]
                           and self.failures[a] < self.failures_to_block
                           and (self.refined[a] or self.arc_agent[a] not in self.unavailable))
        self.dirty_arcs.add(a)

    def fail_arc(self, a: int, agent: str, reason: str) -> None:
        """Arc a was tried and could not be done (logged, so undo takes it back)."""
        self.failed_arcs.add(a)
        self._put(_FAILURES, a, self.failures[a] + 1)
        self._put(_LAST_FAILURE, a, (agent, reason))
        self._active.clear()
        self._arc_changed(a)

    def set_available(self, agent: str, available: bool, reason: str = '') -> bool:
        """Mark an agent (un)available; True when that changed anything. Not logged: it
        is no report, and undo does not bring an agent back."""
        if available == (agent not in self.unavailable):
            return False
        if available:
            del self.unavailable[agent]
        else:
            self.unavailable[agent] = reason
        for a in self._arcs_of_agent.get(agent, ()):
            self._arc_changed(a)
        return True

    def revert(self, log: list) -> None:
        """Undo the changes of `log` (newest first); the changed items become dirty."""
        logged = self._logged
        for i in range(len(log) - 3, -1, -3):
            code, key, old = log[i], log[i + 1], log[i + 2]
            container = logged[code]
            if code >= _FEASIBLE_SET:
                if old:
                    container.add(key)
                else:
                    container.discard(key)
            else:
                container[key] = old
                if code == _FAILURES and not old:
                    self.failed_arcs.discard(key)
            # Every entry is about a node or an arc; marking them changed lets the
            # offered set and the costs follow.
            if code in _NODE_CODES:
                self.dirty_nodes.add(key)
            else:
                self.dirty_arcs.add(key)
        for a in self.dirty_arcs:
            self._arc_changed(a)
        self._active.clear()

    def solve_node(self, n: int) -> None:
        self._run(self._solve_node_steps(n))

    def solve_arc(self, a: int) -> None:
        self._run(self._solve_arc_steps(a))

    # The propagation of a report (activation down into lower graphs, the cascade up when a
    # lower root is solved) is as deep as the hierarchy, which may be deeper than Python's
    # recursion limit. So the steps are generators: each yields the sub-step it needs done
    # first, and `_run` drives them with an explicit stack, in the same depth-first order a
    # recursive call would have.
    @staticmethod
    def _run(step: Iterator) -> None:
        sub = next(step, None)
        if sub is None:         # most reports: no sub-step, no stack
            return
        stack = [step, sub]
        while stack:
            sub = next(stack[-1], None)
            if sub is None:
                stack.pop()
            else:
                stack.append(sub)

    def _solve_node_steps(self, n: int) -> Iterator:
        # _put(_STATUS, n, SOLVED) and _set_discard(_FEASIBLE_SET, n), inline: every
        # node report starts here.
        log, status, feasible = self.log, self.status, self.feasible_nodes
        if status[n] != SOLVED:
            log.extend((_STATUS, n, status[n]))
            status[n] = SOLVED
        self._active.clear()
        if n in feasible:
            log.extend((_FEASIBLE_SET, n, True))
            feasible.discard(n)
        self.dirty_nodes.add(n)
        pending = self.pending
        for a in self.node_users[n]:
            left = pending[a] - 1           # (a _put that always changes, inline)
            log.extend((_PENDING, a, left + 1))
            pending[a] = left
            if not left:
                activation = self._maybe_enable(a)
                if activation is not None:
                    yield activation
        upper = self.upper_of_root.get(n)
        if upper is not None and not self.arc_solved[upper] and self.arc_enabled(upper):
            self.effects.append(f'lower graph done: hyper-arc {self.graph.arcs[upper].name} '
                                f'of {self.graph.scope_of_arc(upper)} solved')
            yield self._solve_arc_steps(upper)

    def _solve_arc_steps(self, a: int) -> Iterator:
        g = self.graph
        self._put(_ARC_SOLVED, a, True)
        self._set_discard(_ENABLED_SET, a)
        self._arc_changed(a)
        for c in g.arcs[a].children:
            # Consuming changes neither c's cost nor its offer (it is solved already);
            # what it changes is the other users' (marked in _arc_changed).
            self._put(_CONSUMED, c, a)
            for b in g.nodes[c].users:
                if b != a:
                    self._put(_BLOCKED, b, self.blocked[b] + 1)
                    self._set_discard(_ENABLED_SET, b)
                    self._arc_changed(b)
        p = g.arcs[a].parent
        if self.status[p] == OPEN:
            self._put(_STATUS, p, FEASIBLE)
            self._set_add(_FEASIBLE_SET, p)
            self.dirty_nodes.add(p)
            if self.auto_solve_parents:
                yield self._solve_node_steps(p)

    def _maybe_enable(self, a: int) -> Optional[Iterator]:
        """Enable arc a if it can run; the activation of its lower instance that this
        starts, if any, is returned as the step to run next."""
        if self.pending[a] or self.blocked[a] or self.arc_solved[a]:
            return None
        self._set_add(_ENABLED_SET, a)
        self.enabled_changed.add(a)      # its offer may change, its cost does not
        lower = self._lower[a]
        if lower is not None and self.status[self.arc_parents[a]] == OPEN and \
                self._active_now(self._arc_instance[a]):
            return self._activate_steps(lower)
        return None

    def _activate_steps(self, inst: int) -> Iterator:
        """A lower instance becomes active: its leaves stand for the upper children."""
        instance = self.graph.instances[inst]
        if inst:
            self.effects.append(f'graph {instance.scope} active')
        for leaf in instance.leaves:
            if self.status[leaf] != OPEN:
                continue
            if inst and self.lower_leaves == LowerLeaves.AUTO:
                yield self._solve_node_steps(leaf)
            else:
                self._put(_STATUS, leaf, FEASIBLE)
                self._set_add(_FEASIBLE_SET, leaf)
                self.dirty_nodes.add(leaf)
