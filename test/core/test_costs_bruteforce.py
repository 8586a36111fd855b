"""SPEC 3: the planner's costs equal those of exhaustive enumeration of solution trees.

The enumerator below is the SPEC's definition, written out with no dynamic programming: a
solution is a choice of one usable arc for every needed node that is neither solved nor
feasible, from the root down, counted per occurrence in the unfolded tree. A solved node
costs 0 and needs nothing; a feasible node (or a leaf) costs its own cost and needs nothing;
an unsolved arc with a consumed child is unusable; a refined arc costs what its lower
graph's root still costs. Many small random graphs (trees, DAGs, hierarchies) are played
with random valid reports and undos, and every state is checked against the enumeration.
"""
from __future__ import annotations

import copy
from fractions import Fraction
from itertools import product
import random
from typing import Optional

import pytest

from andor_planner.core import chains
from andor_planner.core.agents import AgentConfig
from andor_planner.core.costs import CostModel
from andor_planner.core.graph import load_graph
from andor_planner.core.planner import FEASIBLE, HYPERARC, NODE, OPEN, Planner, SOLVED

from planner_snapshots import snapshot, write_file

COSTS = ['0', '0', '1', '1', '2', '3', '5', '0.5', '1.5', '2.25']


@pytest.fixture(autouse=True)
def short_chains(monkeypatch):
    """The cost model keeps costs relative along chains of nodes only where chains are
    long (`chains.MIN_CHAIN`); here, on graphs small enough to enumerate, along every
    chain, so that the enumerator checks that machinery too."""
    monkeypatch.setattr(chains, 'MIN_CHAIN', 2)


#: Graphs whose initial state has more solution trees than this are drawn again.
MAX_TREES = 3000


# ----------------------------------------------------------------------------------------
# random graph files
class GraphText:
    """Builds one graph file: nodes in order, arcs with children, optional lower files."""

    def __init__(self, name: str, rng: random.Random):
        self.name = name
        self.rng = rng
        self.nodes: list[str] = []
        self.arcs: list[tuple[str, str, list[str], str]] = []

    def node(self) -> str:
        name = f'{self.name[0].lower()}{len(self.nodes)}'
        self.nodes.append(name)
        return name

    def arc(self, parent: str, children: list[str], lower: str = '-') -> None:
        suffix = '_human' if self.rng.random() < 0.3 else ''
        self.arcs.append((f'h{len(self.arcs)}{suffix}', parent, children, lower))

    def text(self) -> str:
        rng = self.rng
        lines = [f'{self.name} {len(self.nodes)} {self.nodes[0]}']
        lines += [f'{n} {rng.choice(COSTS)}' for n in self.nodes]
        for name, parent, children, lower in self.arcs:
            lines.append(f'{name} {len(children)} {parent} {rng.choice(COSTS)} {lower}')
            lines += children
        return '\n'.join(lines) + '\n'


def random_tree(name: str, rng: random.Random, lowers: tuple[str, ...] = (),
                max_depth: int = 3, max_nodes: int = 11) -> str:
    """A tree-shaped AND/OR graph: every node is a child of at most one arc."""
    g = GraphText(name, rng)
    todo = [(g.node(), 0)]
    while todo:
        parent, depth = todo.pop(0)
        if depth >= max_depth or len(g.nodes) >= max_nodes or (
                depth and rng.random() < 0.3):
            continue
        for _ in range(rng.randint(1, 3)):
            if len(g.nodes) >= max_nodes:
                break
            children = [g.node() for _ in range(rng.randint(1, 2 if lowers else 3))]
            lower = rng.choice(lowers) if lowers and rng.random() < 0.5 else '-'
            g.arc(parent, children, lower)
            todo.extend((c, depth + 1) for c in children)
    return g.text()


def random_dag(name: str, rng: random.Random, size: int) -> str:
    """A DAG-shaped AND/OR graph: children are drawn from later nodes, so they are shared."""
    g = GraphText(name, rng)
    names = [g.node() for _ in range(size)]
    for i, parent in enumerate(names[:-1]):
        if i and rng.random() < 0.35:
            continue
        later = names[i + 1:]
        for _ in range(rng.randint(1, 3)):
            g.arc(parent, rng.sample(later, rng.randint(1, min(3, len(later)))))
    return g.text()


def random_chain(name: str, rng: random.Random, legs: int,
                 lowers: tuple[str, ...] = ()) -> str:
    """A chain of legs like the table family, each leg with random ways: leg i builds on
    what the legs before it built (its base) directly, through a middle node only that leg
    uses, from its base alone, or not from the base at all (then the leg's cost depends on
    the base only while that way is not the cheapest); now and then an arc uses an older
    leg's result (a node of the chain used outside the next leg)."""
    g = GraphText(name, rng)
    root = g.node()
    base = g.node()
    g.arc(base, [g.node()])
    results = [base]
    for _ in range(legs):
        part, done = g.node(), g.node()
        for _ in range(rng.randint(1, 3)):
            lower = rng.choice(lowers) if lowers and rng.random() < 0.3 else '-'
            roll = rng.random()
            if roll < 0.35:
                g.arc(done, [part, base], lower)
            elif roll < 0.6:
                middle = g.node()
                g.arc(middle, [part, base])
                for _ in range(rng.randint(1, 2)):
                    g.arc(done, [middle])
            elif roll < 0.75:
                g.arc(done, [part], lower)
            elif roll < 0.85 and len(results) > 1:
                g.arc(done, [part, rng.choice(results[:-1])])
            else:
                g.arc(done, [base])
        results.append(done)
        base = done
    g.arc(root, [base])
    if rng.random() < 0.3:
        g.arc(root, [rng.choice(results[:-1]), g.node()])
    return g.text()


# ----------------------------------------------------------------------------------------
# the enumerator
class Enumerator:
    """Every complete solution tree of the planner's current protocol state."""

    def __init__(self, planner: Planner):
        self.p = planner
        g = planner.graph
        self.lower_leaf = {n for inst in g.instances[1:] for n in inst.leaves}
        self.memo: dict[int, list[tuple[Fraction, frozenset]]] = {}

    def node_cost(self, n: int):
        if self.p.lower_leaves == 'auto' and n in self.lower_leaf:
            return 0    # solved for free when the lower graph becomes active
        return self.p.graph.nodes[n].cost

    def usable(self, a: int) -> bool:
        """Not solved, no child consumed, not blocked by failures, and (unless refined: its
        lower graph's arcs are what agents do) its agent is available."""
        p = self.p
        arc = p.graph.arcs[a]
        return (not p.arc_solved(a) and all(p.consumer(c) is None for c in arc.children)
                and p.arc_failures(a) < p.failures_to_block
                and (arc.lower is not None or p.agent_available(p.arc_agent[a])))

    def solutions(self, n: int) -> list[tuple[Fraction, frozenset]]:
        if n in self.memo:
            return self.memo[n]
        p, g = self.p, self.p.graph
        here = (NODE, n)
        if p.node_status(n) == SOLVED:
            out = [(0, frozenset([here]))]
        elif p.node_status(n) == FEASIBLE or not g.nodes[n].producers:
            out = [(self.node_cost(n), frozenset([here]))]
        else:
            out = []
            for a in g.nodes[n].producers:
                if not self.usable(a):
                    continue
                arc = g.arcs[a]
                inputs = list(arc.children)
                own = arc.cost
                if arc.lower is not None:
                    inputs.append(g.instances[arc.lower].root)
                    own = 0
                for combo in product(*(self.solutions(i) for i in inputs)):
                    out.append((self.node_cost(n) + own + sum(c for c, _ in combo),
                                frozenset([here, (HYPERARC, a)]).union(
                                    *(s for _, s in combo))))
        self.memo[n] = out
        return out

    def best(self, item: Optional[tuple[str, int]] = None):
        costs = [c for c, items in self.solutions(self.p.graph.root)
                 if item is None or item in items]
        return min(costs) if costs else None


def count_trees(planner: Planner) -> int:
    g = planner.graph
    memo: dict[int, int] = {}

    def count(n: int) -> int:
        if n not in memo:
            total = 0
            for a in g.nodes[n].producers:
                inputs = list(g.arcs[a].children)
                if g.arcs[a].lower is not None:
                    inputs.append(g.instances[g.arcs[a].lower].root)
                k = 1
                for i in inputs:
                    k *= count(i)
                total += k
            memo[n] = total or 1
        return memo[n]
    return count(g.root)


# ----------------------------------------------------------------------------------------
# independent statement of the protocol's feasible set
def expected_offered(p: Planner) -> tuple[set, set]:
    g = p.graph

    def arc_feasible(a: int) -> bool:
        arc = g.arcs[a]
        return (not p.arc_solved(a) and p.node_status(arc.parent) == OPEN
                and all(p.node_status(c) == SOLVED and p.consumer(c) is None
                        for c in arc.children))

    def active(inst: int) -> bool:
        upper = g.instances[inst].upper_arc
        return upper is None or (arc_feasible(upper) and active(g.arcs[upper].instance))

    nodes = {n.id for n in g.nodes if p.node_status(n.id) == FEASIBLE and active(n.instance)}
    arcs = {a.id for a in g.arcs if a.lower is None and arc_feasible(a.id)
            and p.arc_failures(a.id) < p.failures_to_block and active(a.instance)}
    return nodes, arcs


def check_plan(p: Planner, enum: Enumerator, best, executable: bool) -> None:
    """The plan is one least-cost solution, less what nobody reports, in an order the
    protocol accepts (graphs where no node is needed twice)."""
    g = p.graph
    plan = p.plan()
    for step in plan:
        own = enum.node_cost(step.id) if step.kind == NODE else g.arcs[step.id].cost
        assert step.cost == own
    steps = {(s.kind, s.id) for s in plan}
    assert len(steps) == len(plan)

    def reported(item: tuple[str, int]) -> bool:
        kind, i = item
        if kind == HYPERARC:
            return g.arcs[i].lower is None          # its lower graph's steps stand for it
        if p.node_status(i) == SOLVED:
            return False
        if p.lower_leaves == 'auto' and i in enum.lower_leaf:
            return False                             # solved on activation
        produced = p.node_status(i) != FEASIBLE and g.nodes[i].producers
        return not (produced and p.auto_solve_parents)

    assert any(cost == best and steps == {x for x in items if reported(x)}
               for cost, items in enum.solutions(g.root))
    if executable:
        run = copy.deepcopy(p)
        for step in plan:
            outcome = run.report(step.kind, step.name, step.scope)
            assert outcome.accepted, (step, outcome.reason)
        assert run.solved


def check_state(p: Planner, executable: bool = False) -> None:
    """Everything the planner says about costs, against enumeration and recomputation."""
    enum = Enumerator(p)
    nodes, arcs = expected_offered(p)
    items = p.feasible()
    # Nodes first, then arcs, each in file order (the list is kept between calls).
    assert [(i.kind, i.id) for i, _ in items] == [(NODE, n) for n in sorted(nodes)] + [
        (HYPERARC, a) for a in sorted(arcs)]
    for item, cost in items:
        assert cost == enum.best((item.kind, item.id)), (item, cost)
    best = enum.best()
    assert p.remaining_cost == best
    assert p.dead_end == (best is None)
    if p.dead_end:
        assert p.dead_end_reason()
    if not p.solved and not p.dead_end:
        check_plan(p, enum, best, executable)
    # The incremental update must equal a full recomputation on the same protocol state.
    # Both its plain values and its representation (maps relative to chain nodes, the
    # chains' segment trees, which chain nodes cost INF, which blocks are mixed).
    fresh = CostModel(p.graph, p._state, p.lower_leaves)
    fresh.recompute_all()
    kept = p._costs
    assert (fresh.below_values(), fresh.regret, fresh.arc_regret) == (
        kept.below_values(), kept.regret, kept.arc_regret)
    assert fresh.representation() == kept.representation()


def play(p: Planner, rng: random.Random, max_steps: int = 40, tree: bool = False,
         failures: bool = False) -> int:
    """Random valid reports (and a few undos; with `failures` also failed arcs and agents
    leaving and coming back); check after each; undo to the start."""
    start = snapshot(p)
    check_state(p, tree)
    for _ in range(max_steps):
        if p.solved or p.dead_end:
            break
        items = p.feasible()
        arcs = [item for item, _ in items if item.kind == HYPERARC]
        roll = rng.random()
        if not items:
            break
        if p.history and roll < 0.15:
            assert p.undo().accepted
        elif failures and arcs and roll < 0.3:
            item = rng.choice(arcs)
            outcome = p.report_failure(item.name, item.scope, reason='test')
            assert outcome.accepted, outcome.reason
        elif failures and roll < 0.38:
            agent = rng.choice(p.agents.agents)
            assert p.set_availability(agent, not p.agent_available(agent)).accepted
        else:
            item = rng.choice(items)[0]
            outcome = p.report(item.kind, item.name, item.scope)
            assert outcome.accepted, outcome.reason
        check_state(p, tree)
    steps = len(p.history)
    while p.history:
        assert p.undo().accepted
        check_state(p, tree)
    for agent in p.agents.agents:      # availability is the cell's, not undone
        assert p.set_availability(agent, True).accepted
    assert snapshot(p) == start
    return steps


def load_planner(path: str, rng: random.Random, agents: bool = False
                 ) -> Optional[Planner]:
    """A planner on a random graph; with `agents`, about half the arc names go to the
    human and failures may need one to three reports to block an arc."""
    graph = load_graph(path)
    config = None
    if agents:
        config = AgentConfig(assign={a.name: 'human' for a in graph.arcs
                                     if rng.random() < 0.5})
    planner = Planner(graph, config, auto_solve_parents=rng.random() < 0.3,
                      lower_leaves=rng.choice(['auto', 'report']),
                      failures_to_block=rng.choice([1, 1, 2, 3]) if agents else 1)
    if count_trees(planner) > MAX_TREES:
        return None
    return planner


@pytest.mark.parametrize('seed', range(40))
def test_tree_costs_equal_enumeration(tmp_path, seed):
    rng = random.Random(seed)
    played = 0
    for k in range(4):
        path = write_file(tmp_path, f'tree{k}.txt', random_tree('Tree', rng))
        planner = load_planner(path, rng)
        if planner is None:
            continue
        for _ in range(3):
            played += play(planner, rng, tree=True)
    assert played > 0


@pytest.mark.parametrize('seed', range(40))
def test_dag_costs_equal_enumeration(tmp_path, seed):
    rng = random.Random(1000 + seed)
    played = 0
    for k in range(4):
        path = write_file(tmp_path, f'dag{k}.txt', random_dag('Dag', rng, rng.randint(3, 9)))
        planner = load_planner(path, rng)
        if planner is None:
            continue
        for _ in range(3):
            played += play(planner, rng)
    assert played > 0


@pytest.mark.parametrize('seed', range(25))
def test_hierarchical_costs_equal_enumeration(tmp_path, seed):
    """Arcs refined by lower files, over two and three levels."""
    rng = random.Random(5000 + seed)
    played = 0
    for k in range(2):
        folder = tmp_path / f'h{k}'
        write_file(folder, 'Low.txt', random_tree('Low', rng, max_depth=2, max_nodes=5))
        write_file(folder, 'Mid.txt', random_tree('Mid', rng, ('Low',), max_depth=2,
                                                  max_nodes=5))
        top = write_file(folder, 'Top.txt', random_tree('Top', rng, ('Low', 'Mid'),
                                                        max_depth=2, max_nodes=6))
        planner = load_planner(top, rng)
        if planner is None:
            continue
        for _ in range(3):
            played += play(planner, rng, max_steps=60, tree=True)
    assert played > 0


@pytest.mark.parametrize('seed', range(30))
def test_costs_equal_enumeration_with_failures_and_absent_agents(tmp_path, seed):
    """Failed arcs and unavailable agents, on trees, DAGs and hierarchies: after every
    failure, undo and availability change the costs equal exhaustive enumeration."""
    rng = random.Random(9000 + seed)
    folder = tmp_path / 'f'
    shape = seed % 3
    if shape == 0:
        path = write_file(folder, 'Tree.txt', random_tree('Tree', rng))
    elif shape == 1:
        path = write_file(folder, 'Dag.txt', random_dag('Dag', rng, rng.randint(3, 9)))
    else:
        write_file(folder, 'Low.txt', random_tree('Low', rng, max_depth=2, max_nodes=5))
        path = write_file(folder, 'Top.txt', random_tree('Top', rng, ('Low',), max_depth=2,
                                                         max_nodes=6))
    played = 0
    for _ in range(4):
        planner = load_planner(path, rng, agents=True)
        if planner is None:
            continue
        for _ in range(3):
            played += play(planner, rng, max_steps=60, tree=shape != 1, failures=True)
    assert played > 0 or planner is None


def test_random_hierarchies_really_have_lower_instances(tmp_path):
    """Guards the generator: the hierarchical test must exercise refined arcs."""
    depths = set()
    for seed in range(25):
        rng = random.Random(5000 + seed)
        folder = tmp_path / f's{seed}'
        write_file(folder, 'Low.txt', random_tree('Low', rng, max_depth=2, max_nodes=5))
        write_file(folder, 'Mid.txt', random_tree('Mid', rng, ('Low',), max_depth=2,
                                                  max_nodes=5))
        top = write_file(folder, 'Top.txt', random_tree('Top', rng, ('Low', 'Mid'),
                                                        max_depth=2, max_nodes=6))
        depths.add(load_graph(top).depth)
    assert {2, 3} <= depths


def test_decimal_costs_add_exactly(tmp_path):
    path = write_file(tmp_path, 'Dec.txt', '''
        Dec 4 r
        r 0.1
        a 0.2
        b 0.7
        c 0
        h0 2 r 0.5 -
        a
        b
        h1 1 r 1.4 -
        c
    ''')
    planner = Planner(load_graph(path))
    check_state(planner)
    assert planner.remaining_cost == Fraction(3, 2)      # 0.1 + 0.5 + 0.2 + 0.7
    assert planner.remaining_cost == 1.5                  # exact, no 1.4999999


@pytest.mark.parametrize('seed', range(40))
def test_chain_costs_equal_enumeration(tmp_path, seed):
    """Chain-shaped graphs (where the cost model keeps costs relative along chains), with
    failures, absent agents and undo."""
    rng = random.Random(20000 + seed)
    played = 0
    for k in range(3):
        path = write_file(tmp_path, f'chain{k}.txt',
                          random_chain('Chain', rng, rng.randint(2, 5)))
        planner = load_planner(path, rng, agents=seed % 2 == 1)
        if planner is None:
            continue
        for _ in range(3):
            played += play(planner, rng, max_steps=60, failures=seed % 2 == 1)
    assert played > 0


@pytest.mark.parametrize('seed', range(20))
def test_hierarchical_chain_costs_equal_enumeration(tmp_path, seed):
    """Chains in an upper graph whose legs are refined by chains of a lower graph."""
    rng = random.Random(30000 + seed)
    played = 0
    for k in range(2):
        folder = tmp_path / f'c{k}'
        write_file(folder, 'Low.txt', random_chain('Low', rng, rng.randint(1, 2)))
        top = write_file(folder, 'Top.txt', random_chain('Top', rng, rng.randint(2, 3),
                                                         ('Low',)))
        planner = load_planner(top, rng, agents=True)
        if planner is None:
            continue
        for _ in range(2):
            played += play(planner, rng, max_steps=60, failures=True)
    assert played > 0


def test_random_chains_really_have_long_chains(tmp_path):
    """Guards the generator: the chain tests must exercise long chains of the cost model,
    blocks whose cost depends on their chain only sometimes, and chain nodes used outside
    their chain."""
    longest, mixed_ways, outside = 0, 0, 0
    for seed in range(40):
        rng = random.Random(20000 + seed)
        path = write_file(tmp_path, f'g{seed}.txt', random_chain('Chain', rng, 5))
        chains = Planner(load_graph(path))._costs.chains
        longest = max([longest] + [len(c.nodes) for c in chains.chains])
        outside += len(chains.ext_users)
        mixed_ways += sum(1 for a, f in enumerate(chains.fin) if f < 0 and any(
            chains.frame[i] >= 0 for i in (load_graph(path).arcs[a].parent,)))
    assert longest >= 5 and outside > 0 and mixed_ways > 0
