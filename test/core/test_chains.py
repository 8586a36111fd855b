"""The cost model's chains: per-report work that does not grow with the graph.

On the table family every leg builds on what the legs before it built, so a report changes
the least cost of every node above it. The cost model keeps those costs relative along
chains (`andor_planner.core.chains`); these tests check that the chains are found, that
their segment trees compose exactly, that the work of a report stays bounded as the table
grows, and that the offered list kept between calls is what a fresh planner offers.
"""
from __future__ import annotations

from fractions import Fraction
import random

import pytest

from andor_planner.core.chains import Chain
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.items import INF
from andor_planner.core.planner import Planner
from andor_planner.core.policy import cheapest

from planner_snapshots import all_costs


def fold(alpha: list, beta: list) -> list:
    """below along a chain, one node after the other: min(below of the previous + alpha,
    beta)."""
    out, x = [], INF
    for a, b in zip(alpha, beta):
        x = min(x + a, b)
        out.append(x)
    return out


@pytest.mark.parametrize('seed', range(20))
def test_a_chain_tree_composes_like_a_plain_fold(seed):
    rng = random.Random(seed)

    def number():
        return rng.choice([INF, rng.randint(0, 9), Fraction(rng.randint(0, 9), 4)])

    for _ in range(50):
        m = rng.randint(1, 40)
        alpha = [INF] + [number() for _ in range(m - 1)]     # the bottom has no spine
        beta = [number() for _ in range(m)]
        chain = Chain(list(range(m)))
        chain.build(alpha, beta)
        for _ in range(10):
            pos = rng.randrange(m)
            if pos:
                alpha[pos] = number()
            beta[pos] = number()
            chain.set(pos, alpha[pos], beta[pos])
            expected = fold(alpha, beta)
            assert [chain.value(i) for i in range(m)] == expected == chain.values()
            assert chain.top() == expected[-1]


@pytest.mark.parametrize('hierarchical', [False, True])
def test_the_table_family_is_one_long_chain(tmp_path, hierarchical):
    """The root's chain runs down through the legs. (In the hierarchical table a leg's
    result has one user, the next leg's arc, so it belongs to that leg's block: one chain
    node per two legs.)"""
    legs = 60
    planner = Planner(load_graph(write_table(tmp_path, legs, hierarchical=hierarchical)))
    chains = planner._costs.chains
    root_chain = chains.chain_of[planner.graph.root]
    assert root_chain is not None
    assert len(root_chain.nodes) >= (legs // 2 if hierarchical else legs)
    assert root_chain.nodes[-1] == planner.graph.root


@pytest.mark.parametrize('hierarchical', [False, True])
def test_the_work_of_a_report_does_not_grow_with_the_table(tmp_path, hierarchical):
    """Items the cost model recomputes per report, over a whole cheapest-first run: the
    same bound at 40 legs and at 2000 (absolute costs would rewrite every node above the
    leg being built, thousands per report)."""
    worst = {}
    for legs in (40, 2000):
        planner = Planner(load_graph(write_table(tmp_path / str(legs), legs,
                                                 hierarchical=hierarchical)))
        most = 0
        while not planner.solved:
            item, _ = cheapest(planner.feasible())
            assert planner.report(item.kind, item.name, item.scope).accepted
            most = max(most, planner._costs.last_update_size)
        worst[legs] = most
    assert worst[2000] <= worst[40] <= 40, worst


def test_costs_of_a_long_table_equal_a_fresh_computation_along_a_run(tmp_path):
    """A 200-leg table played with failures, undos and an absent agent: after each change
    the kept costs equal those of a cost model built afresh on the same state."""
    rng = random.Random(7)
    planner = Planner(load_graph(write_table(tmp_path, 200)), failures_to_block=2)
    for step in range(400):
        if planner.solved or planner.dead_end:
            break
        offers = planner.feasible()
        roll = rng.random()
        if planner.history and roll < 0.1:
            assert planner.undo().accepted
        elif roll < 0.2:
            arcs = [i for i, _ in offers if i.kind == 'hyperarc']
            if arcs:
                arc = rng.choice(arcs)
                assert planner.report_failure(arc.name, arc.scope).accepted
        elif roll < 0.23:
            assert planner.set_availability('human', not planner.agent_available('human'))
        else:
            item, _ = cheapest(offers) or rng.choice(offers)
            assert planner.report(item.kind, item.name, item.scope).accepted
        if step % 20 == 0:
            fresh = Planner(planner.graph, failures_to_block=2)
            for agent, reason in planner.unavailable_agents.items():
                fresh.set_availability(agent, False, reason)
            for record in planner.history:
                if record.kind == 'failed':
                    assert fresh.report_failure(record.name, record.scope).accepted
                else:
                    assert fresh.report(record.kind, record.name, record.scope).accepted
            assert all_costs(fresh) == all_costs(planner)
            assert fresh.feasible() == planner.feasible()


def test_offers_read_now_and_then_equal_offers_read_after_every_report(tmp_path):
    """The offered list is patched from what changed since the last read; many reports,
    failures and undos between two reads give the same list as reading after each one."""
    graph = load_graph(write_table(tmp_path, 100))
    every, sometimes = Planner(graph), Planner(graph)
    rng = random.Random(3)
    for step in range(600):
        if every.solved or every.dead_end:
            break
        offers = every.feasible()
        if every.history and rng.random() < 0.1:
            outcomes = [every.undo(), sometimes.undo()]
        else:
            item, _ = cheapest(offers) if rng.random() < 0.8 else rng.choice(offers)
            outcomes = [p.report(item.kind, item.name, item.scope)
                        for p in (every, sometimes)]
        assert all(o.accepted for o in outcomes)
        if step % 37 == 0:
            assert sometimes.feasible() == every.feasible()
    assert sometimes.feasible() == every.feasible()
