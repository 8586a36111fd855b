"""Graphviz DOT of the current state: one cluster per graph instance.

Nodes are ellipses, hyper-arcs small boxes between their children and their parent; a
refined arc points to the cluster of its lower instance with a dashed edge. Colours: solved
green, feasible (offered) gold, consumed grey; arcs blue for robots, orange for the human.
"""
from __future__ import annotations

from .costs import format_cost
from .items import FEASIBLE, SOLVED
from .view import PlannerView

_SOLVED = '#8fd18f'
_FEASIBLE = '#ffd54f'
_CONSUMED = '#c8c8c8'
_HUMAN = '#ff9f43'
_ROBOT = '#74b9ff'


def _quote(text: str) -> str:
    return '"' + text.replace('\\', '\\\\').replace('"', '\\"') + '"'


def to_dot(planner: PlannerView) -> str:
    """The whole hierarchy with the planner's current state."""
    g = planner.graph
    offered_nodes = set(planner.feasible_node_ids())
    offered_arcs = set(planner.feasible_arc_ids())
    human = planner.agents.human
    lines = ['digraph andor {', '  rankdir=BT;', '  compound=true;',
             '  node [fontname="Helvetica", fontsize=10];']
    for inst in g.instances:
        lines.append(f'  subgraph cluster_{inst.id} {{')
        label = inst.scope + ('' if planner.instance_active(inst.id) else ' (inactive)')
        lines.append(f'    label={_quote(label)};')
        for n in inst.nodes:
            node = g.nodes[n]
            attrs = [f'label={_quote(node.name)}']
            if planner.consumer(n) is not None:
                attrs.append(f'style=filled, fillcolor="{_CONSUMED}"')
            elif planner.node_status(n) == SOLVED:
                attrs.append(f'style=filled, fillcolor="{_SOLVED}"')
            elif planner.node_status(n) == FEASIBLE and n in offered_nodes:
                attrs.append(f'style=filled, fillcolor="{_FEASIBLE}"')
            if n == inst.root:
                attrs.append('peripheries=2')
            lines.append(f'    n{n} [{", ".join(attrs)}];')
        for a in inst.arcs:
            arc = g.arcs[a]
            agent = planner.arc_agent[a]
            colour = _HUMAN if agent == human else _ROBOT
            cost = planner.arc_cost(a)
            label = f'{arc.name}\\n{agent}' + ('' if cost is None else f' {format_cost(cost)}')
            fill = (_SOLVED if planner.arc_solved(a) else _FEASIBLE if a in offered_arcs
                    else 'white')
            lines.append(f'    a{a} [shape=box, label={_quote(label)}, style="filled,bold", '
                         f'color="{colour}", fillcolor="{fill}"];')
            lines.append(f'    a{a} -> n{arc.parent};')
            for c in arc.children:
                lines.append(f'    n{c} -> a{a} [arrowhead=none];')
        lines.append('  }')
    for arc in g.arcs:
        if arc.lower is not None:
            lower_root = g.instances[arc.lower].root
            lines.append(f'  n{lower_root} -> a{arc.id} [style=dashed, '
                         f'ltail=cluster_{arc.lower}, label="refines"];')
    lines.append('}')
    return '\n'.join(lines) + '\n'
