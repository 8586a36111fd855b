"""Graphviz DOT of the current state (one cluster per graph instance), for DOT tools.

Nodes are ellipses, hyper-arcs small boxes between their children and their parent; a
refined arc points to the cluster of its lower instance with a dashed edge. Fill colours say
the state (solved green, feasible gold, consumed grey, not yet white), the frame of an arc
its agent (the human orange, the other agents blue, purple, ...); a lower instance that is
not active has a dashed grey frame. A legend node explains the colours.

Every item carries ``id`` (``node:<scope>:<name>``, ``hyperarc:<scope>:<name>``) and
``class`` (``andor-node state-solved``, ``andor-arc state-feasible agent-robot``), and every
cluster ``id="graph:<scope>"`` and ``class="andor-instance active"``: Graphviz copies both
into its SVG, so a page can find and mark items. Nothing reads this text back: the
dashboard draws its own DOT from the structure (``~/graph``, core/graph_document.py).
The colours, the legend and the state words are shared with it.
"""
from __future__ import annotations

from collections.abc import Iterable

from .costs import format_cost
from .graph import GraphInstance
from .graph_document import arc_state, node_state
from .view import PlannerView

#: Fill colour of each item state.
STATE_COLOURS = {
    'solved': '#8fd18f',
    'feasible': '#ffd54f',
    'consumed': '#c8c8c8',
    'blocked': '#f4a6a6',
    'open': '#ffffff',
}
STATE_MEANINGS = {
    'solved': 'solved',
    'feasible': 'feasible (offered now)',
    'consumed': 'consumed',
    'blocked': 'blocked: failed (dashed red frame) or its agent away',
    'open': 'not yet',
}
HUMAN_COLOUR = '#f0932b'
#: Frame colours of the other agents, in the order the agents are configured.
AGENT_COLOURS = ('#2e86de', '#8e44ad', '#16a085', '#c0392b', '#7f8c8d')
INACTIVE_COLOUR = '#9e9e9e'
OUT_OF_PLAY_COLOUR = '#8a8a8a'
BLOCKED_FRAME = '#c0392b'
FONT = 'Helvetica'
#: Between an arc's agent and its cost in the label.
SEPARATOR = ' \u00b7 '
#: The graph's opening statements (rank direction, fonts), the same in every picture.
HEADER = ('digraph andor {', '  rankdir=BT;', '  compound=true;',
          f'  graph [fontname="{FONT}", fontsize=12, labelloc=b, labeljust=l];',
          f'  node [fontname="{FONT}", fontsize=10];',
          f'  edge [fontname="{FONT}", fontsize=9, color="#555555"];')


def _escape(text: str) -> str:
    # A backslash would start one of Graphviz's escapes (\N, \G, \l), a quote end the
    # string, a line break or an entity (&lt;) change what is drawn: each stays text.
    return (text.replace('\\', '\\\\').replace('"', '\\"').replace('&', '&amp;')
            .replace('\n', ' ').replace('\r', ' '))


def quote(*lines: str) -> str:
    """A DOT string drawn as the text given; several lines are joined with DOT's own line
    break (``\\n``), which must not itself be escaped."""
    return '"' + '\\n'.join(_escape(line) for line in lines) + '"'


def html_text(text: str) -> str:
    """Text for an HTML-like label (the legend): no markup can come from it."""
    return (text.replace('&', '&amp;').replace('<', '&lt;').replace('>', '&gt;')
            .replace('"', '&quot;'))


def colours_of(agents: Iterable[str], human: str) -> dict[str, str]:
    """The frame colour of each agent, in the order given (the configured agents first)."""
    others = iter(AGENT_COLOURS)
    colours = {}
    for agent in dict.fromkeys(agents):
        colours[agent] = HUMAN_COLOUR if agent == human else next(others, AGENT_COLOURS[-1])
    return colours


def agent_colours(planner: PlannerView) -> dict[str, str]:
    """The frame colour of every agent of the run."""
    return colours_of((*planner.agents.agents, *planner.arc_agent), planner.agents.human)


def legend(colours: dict[str, str]) -> str:
    """One HTML-like table, a row per colour and line style: a swatch, then its meaning."""
    rows = [f'<tr><td bgcolor="{STATE_COLOURS[s]}" border="1" width="28"> </td>'
            f'<td align="left">{html_text(STATE_MEANINGS[s])}</td></tr>' for s in STATE_COLOURS]
    rows += [f'<tr><td border="2" color="{c}"> </td>'
             f'<td align="left">{html_text(a)}&#39;s hyper-arc</td></tr>'
             for a, c in colours.items()]
    styles = (('\u25ce', 'root of a graph (double ring)'),
              ('- -', 'dashed grey frame: lower graph not active'),
              ('- &gt;', 'dashed arrow: refined by a lower graph'),
              (f'<font color="{OUT_OF_PLAY_COLOUR}">abc</font>',
               'grey text: no remaining solution'))
    rows += [f'<tr><td>{symbol}</td><td align="left">{meaning}</td></tr>'
             for symbol, meaning in styles]
    return ('  legend [id="legend", class="andor-legend", shape=plaintext, label=<'
            '<table border="1" color="#bbbbbb" cellborder="0" cellspacing="2" '
            'cellpadding="3"><tr><td colspan="2" align="left"><b>Legend</b></td></tr>'
            f'{"".join(rows)}</table>>];')


def to_dot(planner: PlannerView) -> str:
    """The whole hierarchy with the planner's current state."""
    g = planner.graph
    offered = (set(planner.feasible_node_ids()), set(planner.feasible_arc_ids()))
    colours = agent_colours(planner)
    lines = list(HEADER)
    for inst in g.instances:
        lines.extend(_cluster(planner, inst, offered, colours))
    for arc in g.arcs:
        if arc.lower is not None:
            lower_root = g.instances[arc.lower].root
            lines.append(f'  n{lower_root} -> a{arc.id} [style=dashed, '
                         f'ltail=cluster_{arc.lower}, label="refines"];')
    lines.append(legend(colours))
    lines.append('}')
    return '\n'.join(lines) + '\n'


def _cluster(planner: PlannerView, inst: GraphInstance, offered: tuple[set, set],
             colours: dict[str, str]) -> list[str]:
    """One graph instance: a cluster of its nodes and hyper-arcs."""
    active = planner.instance_active(inst.id)
    label = inst.scope + ('' if active else ' (inactive)')
    lines = [f'  subgraph cluster_{inst.id} {{',
             f'    id={quote("graph:" + inst.scope)};',
             f'    class="andor-instance {"active" if active else "inactive"}";',
             f'    label={quote(label)};']
    if not active:
        lines.append(f'    style=dashed; color="{INACTIVE_COLOUR}"; '
                     f'fontcolor="{INACTIVE_COLOUR}";')
    for n in inst.nodes:
        lines.append(_node_statement(planner, inst, n, n in offered[0]))
    for a in inst.arcs:
        lines.extend(_arc_statements(planner, inst, a, a in offered[1], colours))
    lines.append('  }')
    return lines


def _node_statement(planner: PlannerView, inst: GraphInstance, n: int, offered: bool) -> str:
    node = planner.graph.nodes[n]
    state = node_state(planner, n, offered)
    attrs = [f'id={quote(f"node:{inst.scope}:{node.name}")}',
             f'class="andor-node state-{state}"', f'label={quote(node.name)}',
             f'style=filled, fillcolor="{STATE_COLOURS[state]}"']
    if n == inst.root:
        attrs.append('peripheries=2')
    return f'    n{n} [{", ".join(attrs)}];'


def _arc_statements(planner: PlannerView, inst: GraphInstance, a: int, offered: bool,
                    colours: dict[str, str]) -> list[str]:
    """A hyper-arc's box (name, agent and cost; why it is blocked) and its edges."""
    arc = planner.graph.arcs[a]
    agent = planner.arc_agent[a]
    cost = planner.arc_cost(a)
    failed = planner.arc_failed_out(a)
    away = arc.lower is None and not planner.agent_available(agent)
    solved = planner.arc_solved(a)
    state = arc_state(planner, a, offered)
    second = agent if cost is None else agent + SEPARATOR + format_cost(cost)
    lines_of_label = [arc.name, second]
    if failed is not None and not solved:
        lines_of_label.append('failed' + (f': {failed[1]}' if failed[1] else ''))
    elif away and state == 'blocked':
        lines_of_label.append(f'{agent} away')
    failed_blocked = failed is not None and state == 'blocked'
    style = '"filled,bold,dashed"' if failed_blocked else '"filled,bold"'
    attrs = [f'id={quote(f"hyperarc:{inst.scope}:{arc.name}")}',
             f'class="andor-arc state-{state} agent-{agent}"', 'shape=box',
             f'label={quote(*lines_of_label)}', f'style={style}',
             f'color="{BLOCKED_FRAME if failed_blocked else colours[agent]}"',
             f'fillcolor="{STATE_COLOURS[state]}"']
    if cost is None and state == 'open':
        attrs.append(f'fontcolor="{OUT_OF_PLAY_COLOUR}"')
    return [f'    a{a} [{", ".join(attrs)}];', f'    a{a} -> n{arc.parent};',
            *(f'    n{c} -> a{a} [arrowhead=none];' for c in arc.children)]
