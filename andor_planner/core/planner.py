"""The planner state: the protocol of reports, the hierarchy, and the costs, kept current.

All mutable state of a run lives here, in flat lists indexed by node and hyper-arc id. Every
change goes through the undo log, so taking a report back is replaying its log backwards.

Costs are a dynamic programme over the AND/OR DAG (never an enumeration of solution trees):

* ``below[n]``: least cost still to pay to have node n solved (0 once solved, its own cost
  while feasible, else its cost plus the best producing arc).
* ``arc_below[a]``: the arc's cost plus ``below`` of its children; a refined arc costs what
  its lower graph's root still costs (the lower root is one more input of the arc).
* ``regret[n]``: how much more than the best remaining solution (``below[root]``) the best
  complete solution that needs n costs; ``arc_regret[a]`` the same for solutions using arc a.
  So an item's cost is ``below[root] + regret``.

Regrets are relative to the root on purpose: solving a step of the best solution lowers the
root's cost, and with absolute values every item of the graph would change; relative to the
root almost nothing does. After a report only the items whose values change are recomputed:
upwards (by topological rank) for ``below``, then downwards for the regrets. The undo log
holds only protocol state; undo reverts it and recomputes the costs the same incremental way.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import itertools
from typing import Iterable, Iterator, NamedTuple, Optional, Union

from .agents import AgentConfig
from .graph import TaskGraph
from .graph_file import Cost
from .outcomes import Outcome

OPEN, FEASIBLE, SOLVED = 0, 1, 2
INF = float('inf')
NODE, HYPERARC = 'node', 'hyperarc'
LOWER_LEAVES_MODES = ('auto', 'report')

Number = Union[Cost, float]


@dataclass(frozen=True, slots=True)
class Item:
    """A node or hyper-arc of one graph instance, as clients see it."""

    kind: str
    id: int
    scope: str
    name: str


class PlanStep(NamedTuple):
    """One step of the plan: an item to report, with its own cost and agent."""

    kind: str
    id: int
    scope: str
    name: str
    cost: Cost
    agent: Optional[str]
    feasible: bool


@dataclass(slots=True)
class _Accepted:
    """One accepted report: what it was and how to take it back."""

    kind: str
    scope: str
    name: str
    agent: Optional[str]
    log: list = field(default_factory=list)


class Planner:
    """Tracks one run of a loaded task graph: reports in, feasible items and costs out."""

    def __init__(self, graph: TaskGraph, agents: Optional[AgentConfig] = None, *,
                 auto_solve_parents: bool = False, lower_leaves: str = 'auto',
                 first_revision: int = 1):
        if lower_leaves not in LOWER_LEAVES_MODES:
            raise ValueError(f'lower_leaves must be one of {LOWER_LEAVES_MODES}, '
                             f'not {lower_leaves!r}')
        self.graph = graph
        self.agents = agents or AgentConfig()
        self.auto_solve_parents = auto_solve_parents
        self.lower_leaves = lower_leaves
        g = graph
        n_nodes = len(g.nodes)
        self.arc_agent: tuple[str, ...] = tuple(self.agents.agent_of(g, a.id) for a in g.arcs)
        # Leaves of a lower instance stand for the upper arc's children; under 'auto' they
        # are solved for free on activation, so they cost nothing.
        lower_leaf = set()
        for inst in g.instances[1:]:
            lower_leaf.update(inst.leaves)
        self._lower_leaf = frozenset(lower_leaf)
        self._ncost: list[Cost] = [
            0 if (lower_leaves == 'auto' and n.id in lower_leaf) else n.cost for n in g.nodes]
        self._abase: list[Cost] = [0 if a.lower is not None else a.cost for a in g.arcs]
        self._inputs: list[tuple[int, ...]] = [
            a.children + ((g.instances[a.lower].root,) if a.lower is not None else ())
            for a in g.arcs]
        self._upper_of_root: dict[int, int] = {
            inst.root: inst.upper_arc for inst in g.instances if inst.upper_arc is not None}
        self._dp_users: list[tuple[int, ...]] = [
            n.users + ((self._upper_of_root[n.id],) if n.id in self._upper_of_root else ())
            for n in g.nodes]
        self._parent = [a.parent for a in g.arcs]
        self._producers = [n.producers for n in g.nodes]
        self._rank = self._topological_ranks(n_nodes)
        # The propagation heaps hold bare ranks (int comparisons are cheaper than tuples).
        self._at_rank = [0] * len(self._rank)
        for item, r in enumerate(self._rank):
            self._at_rank[r] = item
        self._n = n_nodes
        self._root = g.root
        self._node_items = tuple(Item(NODE, n.id, g.instances[n.instance].scope, n.name)
                                 for n in g.nodes)
        self._arc_items = tuple(Item(HYPERARC, a.id, g.instances[a.instance].scope, a.name)
                                for a in g.arcs)
        self._node_instance = tuple(n.instance for n in g.nodes)
        self._arc_instance = tuple(a.instance for a in g.arcs)
        self._refined = tuple(a.lower is not None for a in g.arcs)
        self._active: dict[int, bool] = {}   # instance -> active, valid for one revision
        self._names: dict[str, tuple[str, ...]] = {}   # kind -> sorted names, for hints
        # The initial state is revision `first_revision`: a planner that takes over from
        # another (a graph switch in the node) goes on counting above the old one's.
        self._counters = [0, first_revision - 1]
        self.reset()

    # ------------------------------------------------------------------------------------
    # set-up
    def _topological_ranks(self, n_nodes: int) -> list[int]:
        """Ranks over nodes (ids 0..N-1) and arcs (ids N..): inputs before arcs, arcs
        before their parents."""
        g = self.graph
        total = n_nodes + len(g.arcs)
        indegree = [len(n.producers) for n in g.nodes] + [len(i) for i in self._inputs]
        ready = [i for i in range(total) if indegree[i] == 0]
        rank = [0] * total
        order = 0
        while ready:
            item = ready.pop()
            rank[item] = order
            order += 1
            if item < n_nodes:
                for a in self._dp_users[item]:
                    indegree[n_nodes + a] -= 1
                    if indegree[n_nodes + a] == 0:
                        ready.append(n_nodes + a)
            else:
                p = self._parent[item - n_nodes]
                indegree[p] -= 1
                if indegree[p] == 0:
                    ready.append(p)
        if order != total:  # pragma: no cover - the loader rejects cycles
            raise ValueError('the graph has a cycle')
        return rank

    def reset(self) -> None:
        """Back to the initial state: leaves of the top graph feasible, nothing solved."""
        g = self.graph
        n_nodes, n_arcs = len(g.nodes), len(g.arcs)
        self.status: list[int] = [OPEN] * n_nodes
        self.consumed_by: list[int] = [-1] * n_nodes
        self.arc_solved: list[bool] = [False] * n_arcs
        self.pending: list[int] = [len(a.children) for a in g.arcs]
        self.blocked: list[int] = [0] * n_arcs
        self.feasible_nodes: set[int] = set()
        self.enabled_arcs: set[int] = set()
        self.below: list[Number] = [0] * n_nodes
        self.regret: list[Number] = [INF] * n_nodes
        self.arc_below: list[Number] = [INF] * n_arcs
        self.arc_regret: list[Number] = [INF] * n_arcs
        # Accepted reports since the start, and the revision, which never goes back (clients
        # compare it to see whether anything changed, across resets too).
        self._counters = [0, getattr(self, '_counters', (0, 0))[1]]
        self.history: list[_Accepted] = []
        self._log: list = []
        self._effects: list[str] = []
        self._dirty_nodes: set[int] = set()
        self._dirty_arcs: set[int] = set()
        self._active = {}
        self._plan_cache: tuple[int, list[PlanStep]] = (-1, [])
        self._activate(0)
        self._log = []
        self._effects = []
        self._dirty_nodes = set()
        self._dirty_arcs = set()
        self._recompute_all()
        self._counters[1] += 1

    def _recompute_all(self) -> None:
        n_nodes = self._n
        order = sorted(range(len(self._rank)), key=self._rank.__getitem__)
        for item in order:
            if item < n_nodes:
                self.below[item] = self._node_below(item)
            else:
                self.arc_below[item - n_nodes] = self._arc_below(item - n_nodes)
        for item in reversed(order):
            if item < n_nodes:
                self.regret[item] = self._node_regret(item)
            else:
                self.arc_regret[item - n_nodes] = self._arc_regret(item - n_nodes)

    # ------------------------------------------------------------------------------------
    # queries
    @property
    def revision(self) -> int:
        """Increases with every change of state (accepted report, undo, reset)."""
        return self._counters[1]

    @property
    def accepted_count(self) -> int:
        return self._counters[0]

    @property
    def solved(self) -> bool:
        return self.status[self.graph.root] == SOLVED

    @property
    def remaining_cost(self) -> Optional[Cost]:
        value = self.below[self._root]
        return None if value == INF else value

    @property
    def dead_end(self) -> bool:
        return not self.solved and self.below[self._root] == INF

    def instance_active(self, inst: int) -> bool:
        """A lower instance is active while its upper arc is feasible and unsolved."""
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
            if not self._arc_enabled(upper):
                active = False
                break
            inst = self._arc_instance[upper]
        for seen in chain:
            self._active[seen] = active
        return active

    def _arc_enabled(self, a: int) -> bool:
        return (a in self.enabled_arcs and self.status[self._parent[a]] == OPEN)

    def node_item(self, n: int) -> Item:
        return self._node_items[n]

    def arc_item(self, a: int) -> Item:
        return self._arc_items[a]

    def node_offered(self, n: int) -> bool:
        return self.status[n] == FEASIBLE and self.instance_active(self.graph.nodes[n].instance)

    def arc_offered(self, a: int) -> bool:
        return (self._arc_enabled(a) and self.graph.arcs[a].lower is None
                and self.instance_active(self.graph.arcs[a].instance))

    def feasible_node_ids(self) -> list[int]:
        active, of = self.instance_active, self._node_instance
        return [n for n in sorted(self.feasible_nodes) if active(of[n])]

    def feasible_arc_ids(self) -> list[int]:
        active, of = self.instance_active, self._arc_instance
        status, parent, refined = self.status, self._parent, self._refined
        return [a for a in sorted(self.enabled_arcs)
                if status[parent[a]] == OPEN and not refined[a] and active(of[a])]

    def node_cost(self, n: int) -> Optional[Number]:
        """Least remaining cost of a complete solution that needs node n (None: none)."""
        value = self.below[self._root] + self.regret[n]
        return None if value == INF else value

    def arc_cost(self, a: int) -> Optional[Number]:
        """Least remaining cost of a complete solution that uses arc a (None: none)."""
        value = self.below[self._root] + self.arc_regret[a]
        return None if value == INF else value

    def feasible(self) -> list[tuple[Item, Optional[Number]]]:
        """Offered items with their costs: nodes first, then arcs, each in file order."""
        root_cost = self.below[self._root]
        if root_cost == INF:
            return ([(self._node_items[n], None) for n in self.feasible_node_ids()]
                    + [(self._arc_items[a], None) for a in self.feasible_arc_ids()])
        regret, arc_regret = self.regret, self.arc_regret
        out = [(self._node_items[n], None if regret[n] == INF else root_cost + regret[n])
               for n in self.feasible_node_ids()]
        out += [(self._arc_items[a], None if arc_regret[a] == INF else root_cost + arc_regret[a])
                for a in self.feasible_arc_ids()]
        return out

    def dead_end_reason(self) -> Optional[str]:
        if not self.dead_end:
            return None
        return self._why_not(self.graph.root, 3)

    def _why_not(self, n: int, depth: int) -> str:
        g = self.graph
        node = g.nodes[n]
        scope = g.instances[node.instance].scope
        label = node.name if node.instance == 0 else f'{scope}:{node.name}'
        reasons = []
        for a in node.producers[:4]:
            arc = g.arcs[a]
            if self.blocked[a]:
                c = next(c for c in arc.children if self.consumed_by[c] >= 0)
                reasons.append(f'{arc.name} needs {g.nodes[c].name}, which '
                               f'{g.arcs[self.consumed_by[c]].name} consumed')
                continue
            missing = next((i for i in self._inputs[a] if self.below[i] == INF), None)
            if missing is None:
                continue
            if depth > 0:
                reasons.append(f'{arc.name} needs {self._why_not(missing, depth - 1)}')
            else:
                reasons.append(f'{arc.name} needs {g.nodes[missing].name}, which can no '
                               'longer be produced')
        more = '' if len(node.producers) <= 4 else f' (and {len(node.producers) - 4} more)'
        return f'{label}, which can no longer be produced ({"; ".join(reasons)}{more})'

    def plan(self) -> list[PlanStep]:
        """The least-cost remaining solution, children before parents (a fresh list; the
        computation is cached until the state changes)."""
        if self._plan_cache[0] != self.revision:
            self._plan_cache = (self.revision, self._compute_plan())
        return list(self._plan_cache[1])

    def _compute_plan(self) -> list[PlanStep]:
        g = self.graph
        if self.solved or self.dead_end:
            return []
        steps: list[PlanStep] = []
        seen: set[int] = set()
        # Iterative post-order over needed nodes; an entry (n, False) expands, (n, True)
        # emits the steps that complete n.
        stack: list[tuple[int, Optional[int]]] = [(g.root, None)]
        while stack:
            n, chosen = stack.pop()
            if chosen is None:
                if n in seen:
                    continue
                seen.add(n)
                status = self.status[n]
                if status == SOLVED:
                    continue
                if status == FEASIBLE or not self._producers[n]:
                    if status == FEASIBLE or not (self.lower_leaves == 'auto'
                                                  and n in self._lower_leaf):
                        steps.append(self._node_step(n))
                    continue
                best = min(self._producers[n], key=lambda a: (self.arc_below[a], a))
                stack.append((n, best))
                stack.extend((i, None) for i in reversed(self._inputs[best]))
            else:
                if not self._refined[chosen]:
                    item = self._arc_items[chosen]
                    steps.append(PlanStep(HYPERARC, chosen, item.scope, item.name,
                                          self._abase[chosen], self.arc_agent[chosen],
                                          self.arc_offered(chosen)))
                if not self.auto_solve_parents:
                    steps.append(self._node_step(n))
        return steps

    def _node_step(self, n: int) -> PlanStep:
        item = self._node_items[n]
        return PlanStep(NODE, n, item.scope, item.name, self._ncost[n], None,
                        self.status[n] == FEASIBLE and self.instance_active(
                            self._node_instance[n]))

    def assignments(self) -> dict[str, Optional[int]]:
        """For each agent the least-cost feasible arc it can do, no two agents given arcs
        that share a child or a parent (they would exclude each other)."""
        result: dict[str, Optional[int]] = {agent: None for agent in self.agents.agents}
        taken_nodes: set[int] = set()
        arcs = self.graph.arcs
        ranked = sorted((c, a) for a in self.feasible_arc_ids()
                        if (c := self.arc_regret[a]) != INF)
        for _, a in ranked:
            agent = self.arc_agent[a]
            if result.get(agent) is not None:
                continue
            touched = set(arcs[a].children)
            touched.add(arcs[a].parent)
            if touched & taken_nodes:
                continue
            result[agent] = a
            taken_nodes |= touched
        return result

    # ------------------------------------------------------------------------------------
    # resolving names
    def resolve(self, kind: str, name: str, scope: Optional[str] = None
                ) -> Union[int, str]:
        """The id of the item a report means, or the reason it cannot be found."""
        g = self.graph
        index = g.node_index if kind == NODE else g.arc_index
        by_name = g.nodes_by_name if kind == NODE else g.arcs_by_name
        other = g.arcs_by_name if kind == NODE else g.nodes_by_name
        what = 'node' if kind == NODE else 'hyper-arc'
        if scope is not None:
            found = index.get((scope, name))
            if found is not None:
                return found
            scopes = [i.scope for i in g.instances]
            if scope not in scopes:
                return f'unknown graph scope {scope!r}' + _suggest(scope, sorted(scopes))
            return f'unknown {what} {name!r} in graph {scope}' + _suggest(
                name, self._sorted_names(kind))
        candidates = by_name.get(name, [])
        offered = self.node_offered if kind == NODE else self.arc_offered
        live = [i for i in candidates if offered(i)]
        if len(live) == 1:
            return live[0]
        scope_of = g.scope_of_node if kind == NODE else g.scope_of_arc
        if len(live) > 1:
            return (f'ambiguous {what} name {name!r}: offered in ' + ', '.join(
                scope_of(i) for i in live) + '; say which with {"name": ..., "graph": ...}')
        top = index.get((g.top.scope, name))
        if top is not None:
            return top
        if len(candidates) == 1:
            return candidates[0]
        if candidates:
            return (f'ambiguous {what} name {name!r}: it exists in ' + ', '.join(
                scope_of(i) for i in candidates[:8]) + (' ...' if len(candidates) > 8 else '')
                + '; say which with {"name": ..., "graph": ...}')
        if name in other:
            topic = 'solved_hyperarcs' if kind == NODE else 'solved_nodes'
            return (f'unknown {what} {name!r}: there is a '
                    f'{"hyper-arc" if kind == NODE else "node"} of that name; report it on '
                    f'{topic}')
        return f'unknown {what} {name!r}' + _suggest(name, self._sorted_names(kind))

    def _sorted_names(self, kind: str) -> tuple[str, ...]:
        names = self._names.get(kind)
        if names is None:
            by_name = self.graph.nodes_by_name if kind == NODE else self.graph.arcs_by_name
            names = self._names[kind] = tuple(sorted(by_name))
        return names

    # ------------------------------------------------------------------------------------
    # reports
    def report(self, kind: str, name: str, scope: Optional[str] = None,
               agent: Optional[str] = None) -> Outcome:
        """Apply one report. Rejected reports change nothing."""
        if kind not in (NODE, HYPERARC):
            return Outcome(False, str(kind), name, scope, f'unknown report kind {kind!r}')
        if agent is not None and agent not in self.agents.agents:
            return Outcome(False, kind, name, scope, f'unknown agent {agent!r}; agents are '
                           + ', '.join(self.agents.agents), agent)
        found = self.resolve(kind, name, scope)
        if isinstance(found, str):
            return Outcome(False, kind, name, scope, found, agent)
        g = self.graph
        scope = (g.scope_of_node if kind == NODE else g.scope_of_arc)(found)
        why = self._why_rejected(kind, found)
        if why:
            return Outcome(False, kind, name, scope, why, agent)
        record = _Accepted(kind, scope, name, agent)
        self._log = record.log
        self._effects = []
        if kind == NODE:
            self._solve_node(found)
        else:
            self._solve_arc(found)
        self._put(self._counters, 0, self._counters[0] + 1)
        self._update_costs()
        self._counters[1] += 1
        self.history.append(record)
        effects = tuple(self._effects)
        self._log = []
        self._effects = []
        reason = 'accepted'
        if kind == HYPERARC and agent is not None and agent != self.arc_agent[found]:
            reason = f'accepted (done by {agent}, planned for {self.arc_agent[found]})'
        return Outcome(True, kind, name, scope, reason, agent, effects)

    def report_many(self, items: Iterable[tuple]) -> list[Outcome]:
        """Apply reports in order, each to the state the previous one left."""
        return [self.report(*item) for item in items]

    def undo(self, withdraw: bool = False) -> Outcome:
        """Take back the last accepted report. With `withdraw`, the report was never made
        known (its journal entry could not be written): the revision goes back too, so a
        refused report leaves no trace at all."""
        if not self.history:
            return Outcome(False, 'undo', '', None, 'nothing to undo')
        record = self.history.pop()
        node_state = (self.status, self.consumed_by)
        arc_state = (self.arc_solved, self.blocked)
        for container, key, old in reversed(record.log):
            if isinstance(container, set):
                if old:
                    container.add(key)
                else:
                    container.discard(key)
                continue
            container[key] = old
            if any(container is c for c in node_state):
                self._dirty_nodes.add(key)
            elif any(container is c for c in arc_state):
                self._dirty_arcs.add(key)
        self._log = []
        self._active.clear()
        self._update_costs()
        if withdraw:
            self._counters[1] -= 1
            self._plan_cache = (-1, [])     # it may hold the withdrawn revision's plan
        else:
            self._counters[1] += 1
        return Outcome(True, 'undo', record.name, record.scope,
                       f'took back the report of {record.kind} {record.name}')

    def _why_rejected(self, kind: str, item: int) -> Optional[str]:
        g = self.graph
        if kind == NODE:
            node = g.nodes[item]
            inst = node.instance
            if self.status[item] == SOLVED:
                if self.consumed_by[item] >= 0:
                    return (f'node {node.name} is already solved and consumed by '
                            f'{g.arcs[self.consumed_by[item]].name}')
                return f'node {node.name} is already solved'
            if not self.instance_active(inst):
                return self._inactive_reason(inst)
            if self.status[item] == OPEN:
                makers = ', '.join(g.arcs[a].name for a in node.producers)
                return (f'node {node.name} is not feasible yet: it is produced by {makers}, '
                        'and none of them is solved')
            return None
        arc = g.arcs[item]
        if self.arc_solved[item]:
            return f'hyper-arc {arc.name} is already solved'
        if not self.instance_active(arc.instance):
            return self._inactive_reason(arc.instance)
        if self.blocked[item]:
            c = next(c for c in arc.children if self.consumed_by[c] >= 0)
            return (f'hyper-arc {arc.name} can no longer run: its child {g.nodes[c].name} was '
                    f'consumed by {g.arcs[self.consumed_by[c]].name}')
        parent = self.status[arc.parent]
        if parent != OPEN:
            return (f'hyper-arc {arc.name} is not offered: its parent '
                    f'{g.nodes[arc.parent].name} is already '
                    f'{"solved" if parent == SOLVED else "feasible"}')
        if self.pending[item]:
            missing = [g.nodes[c].name for c in arc.children if self.status[c] != SOLVED]
            return (f'hyper-arc {arc.name} is not feasible yet: child(ren) '
                    + ', '.join(missing) + ' not solved')
        return None

    def _inactive_reason(self, inst: int) -> str:
        g = self.graph
        scope = g.instances[inst].scope
        upper = g.instances[inst].upper_arc
        while upper is not None and g.arcs[upper].instance and not self.instance_active(
                g.arcs[upper].instance):
            upper = g.instances[g.arcs[upper].instance].upper_arc
        arc = g.arcs[upper]
        if self.arc_solved[upper]:
            state = 'it is already solved'
        elif self.blocked[upper] or self.status[arc.parent] != OPEN:
            state = 'it can no longer run'
        else:
            state = 'it is not feasible yet'
        return (f'graph {scope} is not active: it refines hyper-arc {arc.name} of '
                f'{g.scope_of_arc(upper)}, and {state}')

    # ------------------------------------------------------------------------------------
    # state changes (all logged)
    def _put(self, container: list, key: int, value) -> None:
        if container is self.status:   # activity depends on the upper arcs' parents
            self._active.clear()
        old = container[key]
        if old != value or type(old) is not type(value):
            self._log.append((container, key, old))
            container[key] = value

    def _set_add(self, container: set, key: int) -> None:
        if key not in container:
            self._active.clear()
            self._log.append((container, key, False))
            container.add(key)

    def _set_discard(self, container: set, key: int) -> None:
        if key in container:
            self._active.clear()
            self._log.append((container, key, True))
            container.discard(key)

    # The propagation of a report (activation down into lower graphs, the cascade up when a
    # lower root is solved) is as deep as the hierarchy, which may be deeper than Python's
    # recursion limit. So the steps are generators: each yields the sub-step it needs done
    # first, and `_run` drives them with an explicit stack, in the same depth-first order a
    # recursive call would have.
    @staticmethod
    def _run(step: Iterator) -> None:
        stack = [step]
        while stack:
            sub = next(stack[-1], None)
            if sub is None:
                stack.pop()
            else:
                stack.append(sub)

    def _solve_node(self, n: int) -> None:
        self._run(self._solve_node_steps(n))

    def _solve_arc(self, a: int) -> None:
        self._run(self._solve_arc_steps(a))

    def _activate(self, inst: int) -> None:
        self._run(self._activate_steps(inst))

    def _solve_node_steps(self, n: int) -> Iterator:
        self._put(self.status, n, SOLVED)
        self._set_discard(self.feasible_nodes, n)
        self._dirty_nodes.add(n)
        for a in self.graph.nodes[n].users:
            self._put(self.pending, a, self.pending[a] - 1)
            if self.pending[a] == 0:
                yield self._maybe_enable_steps(a)
        upper = self._upper_of_root.get(n)
        if upper is not None and not self.arc_solved[upper] and self._arc_enabled(upper):
            self._effects.append(f'lower graph done: hyper-arc {self.graph.arcs[upper].name} '
                                 f'of {self.graph.scope_of_arc(upper)} solved')
            yield self._solve_arc_steps(upper)

    def _solve_arc_steps(self, a: int) -> Iterator:
        g = self.graph
        self._put(self.arc_solved, a, True)
        self._set_discard(self.enabled_arcs, a)
        self._dirty_arcs.add(a)
        for c in g.arcs[a].children:
            self._put(self.consumed_by, c, a)
            self._dirty_nodes.add(c)
            for b in g.nodes[c].users:
                if b != a:
                    self._put(self.blocked, b, self.blocked[b] + 1)
                    self._set_discard(self.enabled_arcs, b)
        p = g.arcs[a].parent
        if self.status[p] == OPEN:
            self._put(self.status, p, FEASIBLE)
            self._set_add(self.feasible_nodes, p)
            self._dirty_nodes.add(p)
            if self.auto_solve_parents:
                yield self._solve_node_steps(p)

    def _maybe_enable_steps(self, a: int) -> Iterator:
        if self.pending[a] or self.blocked[a] or self.arc_solved[a]:
            return
        self._set_add(self.enabled_arcs, a)
        self._dirty_arcs.add(a)
        lower = self.graph.arcs[a].lower
        if lower is not None and self.status[self._parent[a]] == OPEN and \
                self.instance_active(self.graph.arcs[a].instance):
            yield self._activate_steps(lower)

    def _activate_steps(self, inst: int) -> Iterator:
        """A lower instance becomes active: its leaves stand for the upper children."""
        instance = self.graph.instances[inst]
        if inst:
            self._effects.append(f'graph {instance.scope} active')
        for leaf in instance.leaves:
            if self.status[leaf] != OPEN:
                continue
            if inst and self.lower_leaves == 'auto':
                yield self._solve_node_steps(leaf)
            else:
                self._put(self.status, leaf, FEASIBLE)
                self._set_add(self.feasible_nodes, leaf)
                self._dirty_nodes.add(leaf)

    # ------------------------------------------------------------------------------------
    # costs
    def _node_below(self, n: int) -> Number:
        status = self.status[n]
        if status == SOLVED:
            return 0
        if status == FEASIBLE or not self._producers[n]:
            return self._ncost[n]
        arc_below = self.arc_below
        best = min(arc_below[a] for a in self._producers[n])
        return INF if best == INF else self._ncost[n] + best

    def _arc_below(self, a: int) -> Number:
        if self.arc_solved[a] or self.blocked[a]:
            return INF
        total = self._abase[a]
        below = self.below
        for i in self._inputs[a]:
            total += below[i]
        return total

    def _node_regret(self, n: int) -> Number:
        if n == self.graph.root:
            return 0
        if self.below[n] == INF:
            return INF
        arc_regret = self.arc_regret
        best = INF
        for a in self._dp_users[n]:
            r = arc_regret[a]
            if r < best:
                best = r
        return best

    def _arc_regret(self, a: int) -> Number:
        """regret[parent] plus how much worse a is than the parent's best arc."""
        p = self._parent[a]
        if self.status[p] != OPEN:
            return INF
        ab = self.arc_below[a]
        up = self.regret[p]
        bp = self.below[p]
        if ab == INF or up == INF or bp == INF:
            return INF
        return up + self._ncost[p] + ab - bp

    def _update_costs(self) -> None:
        """Recompute only what the last changes can reach (values are not logged)."""
        n_nodes = self._n
        rank, at_rank = self._rank, self._at_rank
        below, arc_below = self.below, self.arc_below
        regret, arc_regret = self.regret, self.arc_regret
        producers, dp_users, inputs, parent = (self._producers, self._dp_users, self._inputs,
                                               self._parent)
        nodes = self.graph.nodes
        heap: list[int] = []
        queued: set[int] = set()
        heappush, heappop = heapq.heappush, heapq.heappop

        def push(item: int) -> None:
            r = rank[item]
            if r not in queued:
                queued.add(r)
                heappush(heap, r)

        for n in self._dirty_nodes:
            push(n)
            for a in nodes[n].users:
                push(n_nodes + a)
        for a in self._dirty_arcs:
            push(n_nodes + a)
        changed_nodes: list[int] = []
        changed_arcs: list[int] = []
        while heap:
            item = at_rank[heappop(heap)]
            if item < n_nodes:
                value = self._node_below(item)
                if value != below[item]:
                    below[item] = value
                    changed_nodes.append(item)
                    for a in dp_users[item]:
                        push(n_nodes + a)
            else:
                a = item - n_nodes
                value = self._arc_below(a)
                if value != arc_below[a]:
                    arc_below[a] = value
                    changed_arcs.append(a)
                    push(parent[a])
        # Downwards, parents first. A changed below[p] changes the regret of every arc
        # producing p; a changed arc_below changes that arc's regret.
        heap = []
        queued = set()

        def push_down(item: int) -> None:
            r = rank[item]
            if r not in queued:
                queued.add(r)
                heappush(heap, -r)

        for n in itertools.chain(changed_nodes, self._dirty_nodes):
            push_down(n)
            for a in producers[n]:
                push_down(n_nodes + a)
        for a in itertools.chain(changed_arcs, self._dirty_arcs):
            push_down(n_nodes + a)
        while heap:
            item = at_rank[-heappop(heap)]
            if item < n_nodes:
                value = self._node_regret(item)
                if value != regret[item]:
                    regret[item] = value
                    for a in producers[item]:
                        push_down(n_nodes + a)
            else:
                a = item - n_nodes
                value = self._arc_regret(a)
                if value != arc_regret[a]:
                    arc_regret[a] = value
                    for i in inputs[a]:
                        push_down(i)
        self._dirty_nodes = set()
        self._dirty_arcs = set()


#: "Did you mean" compares with this many names on each side of the unknown one in sorted
#: order (typos late in a name keep its prefix), so even a flood of unknown names on a big
#: graph gets each rejection in well under a millisecond.
SUGGESTION_WINDOW = 12


def _suggest(name: str, known: Union[list[str], tuple[str, ...]]) -> str:
    """`known` must be sorted."""
    import bisect
    import difflib
    if len(name) > 100 or not known:
        return ''
    at = bisect.bisect_left(known, name)
    near = list(known[max(0, at - SUGGESTION_WINDOW):at + SUGGESTION_WINDOW])
    if len(known) > 2 * SUGGESTION_WINDOW:
        # Also names of the same length near the start: a typo in the first letters.
        near += [k for k in known[:SUGGESTION_WINDOW * 4] if len(k) == len(name)]
    close = difflib.get_close_matches(name, dict.fromkeys(near), n=3)
    return ('; did you mean ' + ' or '.join(repr(c) for c in close) + '?') if close else ''
