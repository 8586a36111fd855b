"""The JSON documents the planner publishes: feasible set, plan, assignments, events.

Every document has a ``"schema"`` field naming its kind and version; a client should check it.
Costs are JSON numbers (integers stay integers) or ``null`` where no remaining solution
contains the item.
"""
from __future__ import annotations

import json
from typing import Optional

from .costs import cost_json
from .items import HYPERARC, Item, NODE, PlanStep
from .outcomes import Outcome
from .plan import plan_extent
from .stuck import stuck_json
from .view import PlannerView

SCHEMA_FEASIBLE = 'andor_planner/feasible/1'
SCHEMA_PLAN = 'andor_planner/plan/1'
SCHEMA_ASSIGNMENTS = 'andor_planner/assignments/1'
SCHEMA_EVENT = 'andor_planner/event/2'


def item_json(planner: PlannerView, item: Item, cost) -> dict:
    """One offered node or hyper-arc."""
    out = {'kind': item.kind, 'graph': item.scope, 'name': item.name,
           'cost': cost_json(cost)}
    if item.kind == HYPERARC:
        g = planner.graph
        arc = g.arcs[item.id]
        out['agent'] = planner.arc_agent[item.id]
        out['parent'] = g.nodes[arc.parent].name
        out['children'] = [g.nodes[c].name for c in arc.children]
    return out


def step_json(step: PlanStep) -> dict:
    out = {'kind': step.kind, 'graph': step.scope, 'name': step.name,
           'cost': cost_json(step.cost), 'feasible': step.feasible}
    if step.kind == HYPERARC:
        out['agent'] = step.agent
    return out


def plan_summary(planner: PlannerView, plan: Optional[list[PlanStep]] = None) -> dict:
    """What the status fields take from the plan: progress (reports accepted, steps left)
    and whether the human has a step in it. Without `plan`, counted from the plan's order
    without making its steps (`plan.plan_extent`: the same figures, in a third of the
    time, and nothing kept)."""
    done = planner.accepted_count
    human = planner.agents.human
    if plan is None:
        remaining, human_needed = plan_extent(planner, human)
    else:
        remaining, human_needed = len(plan), any(s.agent == human for s in plan)
    total = done + remaining
    return {'progress': {'done': done, 'remaining': remaining,
                         'fraction': round(done / total, 4) if total else 1.0},
            'human_needed': human_needed}


def status_fields(planner: PlannerView, summary: dict) -> dict:
    """The run's status as ~/feasible and ~/get_plan show it; `summary` is
    `plan_summary`'s (of this state's plan, or of an earlier one: see the node's
    progress_period).

    At a dead end no completion is claimed: ``progress.fraction`` is null (the steps done
    are still counted), and ``stuck`` says why and what can be done (`stuck.stuck_json`;
    null when the run is not stuck)."""
    progress = summary['progress']
    dead_end = planner.dead_end
    if dead_end:
        progress = {**progress, 'fraction': None}
    return {
        'graph': planner.graph.top.scope,
        'revision': planner.revision,
        'solved': planner.solved,
        'dead_end': dead_end,
        'dead_end_reason': planner.dead_end_reason(),
        'stuck': stuck_json(planner),
        'remaining_cost': cost_json(planner.remaining_cost),
        'progress': progress,
        'human_needed': summary['human_needed'],
        'blocked': blocked_json(planner),
        'agents': agents_json(planner),
    }


def _status(planner: PlannerView, plan: list[PlanStep]) -> dict:
    return status_fields(planner, plan_summary(planner, plan))


def blocked_json(planner: PlannerView) -> list[dict]:
    """Hyper-arcs blocked by failures (and still unsolved), with the last failure."""
    out = []
    for a in planner.failed_arc_ids():
        if planner.arc_blocked(a) is not None:
            continue            # a child was consumed since: it could not run anyway
        item = planner.arc_item(a)
        agent, reason = planner.arc_failed_out(a) or ('', '')
        out.append({'graph': item.scope, 'name': item.name, 'agent': agent,
                    'planned_agent': planner.arc_agent[a], 'reason': reason,
                    'failures': planner.arc_failures(a)})
    return out


def agents_json(planner: PlannerView) -> dict[str, dict]:
    """Every agent, available or not (with the reason)."""
    unavailable = planner.unavailable_agents
    return {agent: {'available': agent not in unavailable,
                    'reason': unavailable.get(agent, '')} for agent in planner.agents.agents}


def feasible_document(planner: PlannerView, plan: Optional[list[PlanStep]] = None) -> dict:
    """What can be done now (nodes to confirm, hyper-arcs to run) and the run's status."""
    if plan is None:
        plan = planner.plan()
    doc = {'schema': SCHEMA_FEASIBLE}
    doc.update(_status(planner, plan))
    doc['feasible'] = [item_json(planner, item, cost) for item, cost in planner.feasible()]
    return doc


def plan_document(planner: PlannerView) -> dict:
    """The least-cost remaining plan, in an executable order, plus the feasible set."""
    plan = planner.plan()
    doc = {'schema': SCHEMA_PLAN}
    doc.update(_status(planner, plan))
    agents: dict[str, int] = {}
    for step in plan:
        if step.agent is not None:
            agents[step.agent] = agents.get(step.agent, 0) + 1
    doc['steps'] = [step_json(s) for s in plan]
    doc['agents_in_plan'] = agents
    doc['feasible'] = [item_json(planner, item, cost) for item, cost in planner.feasible()]
    return doc


def assignments_document(planner: PlannerView,
                         assignments: Optional[dict[str, Optional[int]]] = None) -> dict:
    """Agent -> the hyper-arc it should do now (or null)."""
    if assignments is None:
        assignments = planner.assignments()
    out = {}
    for agent, arc in assignments.items():
        if arc is None:
            out[agent] = None
        else:
            item = planner.arc_item(arc)
            out[agent] = {'graph': item.scope, 'name': item.name,
                          'cost': cost_json(planner.arc_cost(arc))}
    return {'schema': SCHEMA_ASSIGNMENTS, 'graph': planner.graph.top.scope,
            'revision': planner.revision, 'assignments': out}


def event_document(outcome: Outcome, revision: int, source: str) -> dict:
    """One report, undo or reset, accepted or rejected: `code` (a RejectionCode's value,
    null when accepted) for programs, `reason` for people. Schema 2 added `code`."""
    return {'schema': SCHEMA_EVENT, 'source': source, 'accepted': outcome.accepted,
            'code': None if outcome.code is None else str(outcome.code),
            'action': outcome.action, 'name': outcome.name, 'graph': outcome.scope,
            'agent': outcome.agent, 'reason': outcome.reason,
            'effects': list(outcome.effects), 'revision': revision}


def scoped_name(item: Item) -> str:
    """``scope:name``, the form `next_action` carries."""
    return item.scoped_name


def dumps(doc: dict) -> str:
    return json.dumps(doc, separators=(',', ':'), ensure_ascii=False)


__all__ = ['NODE', 'HYPERARC', 'feasible_document', 'plan_document', 'assignments_document',
           'event_document', 'cost_json', 'dumps', 'scoped_name']
