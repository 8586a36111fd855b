"""A stuck run told as it is: the ``stuck`` object of ~/feasible.

At a dead end the run is either stuck for good as things stand (``dead_end``), or it only
waits for an agent marked unavailable (``waiting_for_agent``): it would not be a dead end if
that agent came back, which the cost model is asked directly
(`PlannerView.dead_end_if_available`). The reason is the same one ``dead_end_reason``
gives (`explain.unreachable_tree`), written for people: a one-sentence headline naming the
first cause, the whole chain as plain lines, and what can be done (`remedies`).

Names are the graph's own, made readable: a lower graph is named by its graph name and
the arc it refines (scope ``TableAssembly:h1:ConnectLegPlate`` reads "ConnectLegPlate for
h1"); no scopes, no nested brackets.
"""
from __future__ import annotations

from typing import Optional, TYPE_CHECKING

from .explain import (AWAY, CONSUMED, FAILED, NEEDS, NEEDS_UNEXPLAINED, Unreachable,
                      unreachable_tree)

if TYPE_CHECKING:   # pragma: no cover
    from .view import PlannerView

DEAD_END, WAITING_FOR_AGENT = 'dead_end', 'waiting_for_agent'
#: Remedy actions (the ``action`` of each entry of ``remedies``).
AGENT_BACK, UNDO_FAILURE, RESET = 'agent_back', 'undo_failure', 'reset'
#: The kind of history record a failure report leaves (planner.FAILED; not imported:
#: the planner imports the view, which a reader of this module already has).
_FAILED_REPORT = 'failed'
#: Lines of `chain` written before the rest is only counted; and nodes visited at most.
CHAIN_LINES, _CHAIN_VISITS = 40, 10000
_NEEDS = (NEEDS, NEEDS_UNEXPLAINED)


def stuck_json(planner: 'PlannerView') -> Optional[dict]:
    """The ``stuck`` object of ~/feasible: null unless the run is at a dead end."""
    if not planner.dead_end:
        return None
    first = _first_cause(planner)
    waiting = _waiting_for(planner)
    doc: dict = {'kind': WAITING_FOR_AGENT if waiting else DEAD_END,
                 'headline': headline(planner, first),
                 'chain': chain_lines(planner, first),
                 'remedies': remedies(planner, waiting)}
    if waiting:
        reason = planner.unavailable_agents.get(waiting, '')
        doc['agent'] = waiting
        doc['away_reason'] = reason
        doc['waiting'] = f'waiting for the {waiting}: away' + (f', {reason}' if reason else '')
    return doc


def _waiting_for(planner: 'PlannerView') -> Optional[str]:
    """The first unavailable agent whose return alone ends the dead end, or None."""
    for agent in planner.unavailable_agents:
        if not planner.dead_end_if_available([agent]):
            return agent
    return None


def remedies(planner: 'PlannerView', waiting: Optional[str]) -> list[dict]:
    """What can be done: the agent to come back, the last failure to undo, a reset."""
    out = []
    if waiting:
        out.append({'action': AGENT_BACK, 'agent': waiting})
    history = getattr(planner, 'history', None) or ()   # a Planner's; a bare view has none
    if history and history[-1].kind == _FAILED_REPORT:
        last = history[-1]
        out.append({'action': UNDO_FAILURE, 'graph': last.scope, 'name': last.name,
                    'agent': last.agent, 'text': f'undo the last failure ({last.name} by the '
                    f'{last.agent}, in {where(last.scope)})'})
    out.append({'action': RESET})
    for entry in out:
        entry.setdefault('text', _remedy_text(entry))
    return out


def _remedy_text(entry: dict) -> str:
    if entry['action'] == AGENT_BACK:
        return f'the {entry["agent"]} comes back'
    return 'reset the task and start again'


def where(scope: str) -> str:
    """A scope in words: the top graph's name, or the innermost lower graph's name and
    the arc it refines (``A:h1:B`` -> "B for h1")."""
    fields = scope.split(':')
    if len(fields) < 3:
        return fields[0]
    return f'{fields[-1]} for {fields[-2]}'


def _node_words(planner: 'PlannerView', n: int) -> tuple[str, str]:
    """What node n is, in words, and the verb its loss takes ("produced" or "finished":
    the root of a lower graph stands for the whole lower graph)."""
    g = planner.graph
    node = g.nodes[n]
    if node.instance == 0:
        return node.name, 'produced'
    instance = g.instances[node.instance]
    if instance.root == n:
        return where(instance.scope), 'finished'
    return f'{node.name} in {where(instance.scope)}', 'produced'


def _join(words: list[str], word: str = 'and') -> str:
    if len(words) < 2:
        return ''.join(words)
    comma = ',' if len(words) > 2 else ''
    return ', '.join(words[:-1]) + f'{comma} {word} ' + words[-1]


def _causes_words(planner: 'PlannerView', tree: Unreachable, follow: bool) -> list[str]:
    """The causes of one node, each in a clause; failures of one agent in one clause,
    arcs in want of the same consumed node too. `follow` (the chain's lines): an absent
    agent's clause names the agent's arcs too."""
    g = planner.graph
    arc = g.arcs
    failed: dict[str, list[str]] = {}
    consumed: dict[tuple[int, int], list[str]] = {}
    away: dict[str, list[str]] = {}
    needs: list[str] = []
    for c in tree.causes:
        name = arc[c.arc].name
        if c.kind == FAILED:
            failed.setdefault(c.agent, []).append(name)
        elif c.kind == CONSUMED:
            consumed.setdefault((c.node, c.by), []).append(name)
        elif c.kind == AWAY:
            away.setdefault(c.agent, []).append(name)
        else:
            what, verb = _node_words(planner, c.node)
            if verb == 'finished':
                needs.append(f'{name} needs {what} to be finished')
            else:
                needs.append(f'{name} needs {what}')
    out = [f'the {agent} could not do {_join(names, "or")}' for agent, names in failed.items()]
    for (node, by), names in consumed.items():
        verb = 'needs' if len(names) == 1 else 'need'
        out.append(f'{_join(names)} {verb} {g.nodes[node].name}, which {arc[by].name} '
                   'used up')
    out.extend(needs)
    for agent, names in away.items():
        reason = planner.unavailable_agents.get(agent, '')
        clause = f'the {agent} is away' + (f' ({reason})' if reason else '')
        if follow:
            clause += (f', and {_join(names)} ' + ('is' if len(names) == 1 else 'are')
                       + ' theirs')
        out.append(clause)
    if tree.more:
        out.append(f'{tree.more} other ways are not shown')
    return out


def _level(planner: 'PlannerView', n: int) -> Unreachable:
    """Node n's causes, one level: a need of another node is followed by the caller (a
    chain of needs can be as long as the task: no recursion)."""
    return unreachable_tree(planner, n, depth=0)


def _first_cause(planner: 'PlannerView') -> Unreachable:
    """The node the trouble starts at: down the first chain of needs from the root, to
    the first node whose causes are not all needs of other nodes that cannot be had."""
    tree = _level(planner, planner.graph.root)
    seen = {tree.node}
    while tree.causes and all(c.kind in _NEEDS for c in tree.causes):
        n = tree.causes[0].node
        if n in seen:          # (a graph is acyclic; a guard costs nothing)
            break
        seen.add(n)
        tree = _level(planner, n)
    return tree


def _line(planner: 'PlannerView', tree: Unreachable, follow: bool, join) -> str:
    what, verb = _node_words(planner, tree.node)
    causes = _causes_words(planner, tree, follow)
    # Not capitalised: a line starts with a name, and names are the graph's as written.
    return f'{what} can no longer be {verb}' + (': ' + join(causes) if causes else '') + '.'


def headline(planner: 'PlannerView', first: Unreachable) -> str:
    """One plain sentence: the first cause (`_first_cause`), in the task's words."""
    return _line(planner, first, False, _join)


def chain_lines(planner: 'PlannerView', first: Unreachable) -> list[str]:
    """The whole reason, one plain line per node that can no longer be had, from the
    task's final node down to the first causes (depth first, each node once). Beyond
    CHAIN_LINES lines one line says how many were left out, and the first cause's line
    ends the list."""
    lines: list[str] = []
    left_out = 0
    shown_first = False
    seen: set[int] = set()
    stack = [planner.graph.root]
    while stack:
        n = stack.pop()
        if n in seen:
            continue
        seen.add(n)
        if len(lines) >= CHAIN_LINES:
            left_out += 1
            if len(seen) > _CHAIN_VISITS:
                break
        tree = _level(planner, n)
        if len(lines) < CHAIN_LINES:
            lines.append(_line(planner, tree, True, '; '.join))
            shown_first = shown_first or n == first.node
        stack.extend(reversed([c.node for c in tree.causes if c.kind in _NEEDS]))
    if not shown_first:
        if left_out:
            lines.append(f'… {left_out} more lines like these …' if not stack else
                         '… many more lines like these …')
        lines.append(_line(planner, first, True, '; '.join))
    return lines
