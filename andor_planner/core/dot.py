"""Graphviz DOT of the current state (one cluster per graph instance), and its reader.

Nodes are ellipses, hyper-arcs small boxes between their children and their parent; a
refined arc points to the cluster of its lower instance with a dashed edge. Fill colours say
the state (solved green, feasible gold, consumed grey, not yet white), the frame of an arc
its agent (the human orange, the other agents blue, purple, ...); a lower instance that is
not active has a dashed grey frame. A legend node explains the colours.

Every item carries ``id`` (``node:<scope>:<name>``, ``hyperarc:<scope>:<name>``) and
``class`` (``andor-node state-solved``, ``andor-arc state-feasible agent-robot``), and every
cluster ``id="graph:<scope>"`` and ``class="andor-instance active"``: Graphviz copies both
into its SVG, so a page can find and mark items, and `read_dot` turns the text back into
the instances and items drawn, for a view without Graphviz.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import re
from typing import Optional

from .costs import format_cost
from .graph import GraphInstance
from .items import FEASIBLE, SOLVED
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
_INACTIVE = '#9e9e9e'
_OUT_OF_PLAY = '#8a8a8a'
_FONT = 'Helvetica'
_SEPARATOR = ' \u00b7 '   # between an arc's agent and its cost in the label


def _escape(text: str) -> str:
    return text.replace('\\', '\\\\').replace('"', '\\"')


def _quote(*lines: str) -> str:
    """A DOT string; several lines are joined with DOT's own line break (``\\n``), which
    must not itself be escaped."""
    return '"' + '\\n'.join(_escape(line) for line in lines) + '"'


def _html(text: str) -> str:
    return text.replace('&', '&amp;').replace('<', '&lt;').replace('>', '&gt;')


_BLOCKED_FRAME = '#c0392b'


def agent_colours(planner: PlannerView) -> dict[str, str]:
    """The frame colour of every agent of the run."""
    others = iter(AGENT_COLOURS)
    colours = {}
    for agent in dict.fromkeys((*planner.agents.agents, *planner.arc_agent)):
        if agent == planner.agents.human:
            colours[agent] = HUMAN_COLOUR
        else:
            colours[agent] = next(others, AGENT_COLOURS[-1])
    return colours


def _legend(colours: dict[str, str]) -> str:
    """One HTML-like table, a row per colour and line style: a swatch, then its meaning."""
    rows = [f'<tr><td bgcolor="{STATE_COLOURS[s]}" border="1" width="28"> </td>'
            f'<td align="left">{_html(STATE_MEANINGS[s])}</td></tr>' for s in STATE_COLOURS]
    rows += [f'<tr><td border="2" color="{c}"> </td>'
             f'<td align="left">{_html(a)}&#39;s hyper-arc</td></tr>'
             for a, c in colours.items()]
    styles = (('\u25ce', 'root of a graph (double ring)'),
              ('- -', 'dashed grey frame: lower graph not active'),
              ('- &gt;', 'dashed arrow: refined by a lower graph'),
              (f'<font color="{_OUT_OF_PLAY}">abc</font>', 'grey text: no remaining solution'))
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
    lines = ['digraph andor {', '  rankdir=BT;', '  compound=true;',
             f'  graph [fontname="{_FONT}", fontsize=12, labelloc=b, labeljust=l];',
             f'  node [fontname="{_FONT}", fontsize=10];',
             f'  edge [fontname="{_FONT}", fontsize=9, color="#555555"];']
    for inst in g.instances:
        lines.extend(_cluster(planner, inst, offered, colours))
    for arc in g.arcs:
        if arc.lower is not None:
            lower_root = g.instances[arc.lower].root
            lines.append(f'  n{lower_root} -> a{arc.id} [style=dashed, '
                         f'ltail=cluster_{arc.lower}, label="refines"];')
    lines.append(_legend(colours))
    lines.append('}')
    return '\n'.join(lines) + '\n'


def _cluster(planner: PlannerView, inst: GraphInstance, offered: tuple[set, set],
             colours: dict[str, str]) -> list[str]:
    """One graph instance: a cluster of its nodes and hyper-arcs."""
    active = planner.instance_active(inst.id)
    label = inst.scope + ('' if active else ' (inactive)')
    lines = [f'  subgraph cluster_{inst.id} {{',
             f'    id={_quote("graph:" + inst.scope)};',
             f'    class="andor-instance {"active" if active else "inactive"}";',
             f'    label={_quote(label)};']
    if not active:
        lines.append(f'    style=dashed; color="{_INACTIVE}"; fontcolor="{_INACTIVE}";')
    for n in inst.nodes:
        lines.append(_node_statement(planner, inst, n, n in offered[0]))
    for a in inst.arcs:
        lines.extend(_arc_statements(planner, inst, a, a in offered[1], colours))
    lines.append('  }')
    return lines


def _node_statement(planner: PlannerView, inst: GraphInstance, n: int, offered: bool) -> str:
    node = planner.graph.nodes[n]
    if planner.consumer(n) is not None:
        state = 'consumed'
    elif planner.node_status(n) == SOLVED:
        state = 'solved'
    elif planner.node_status(n) == FEASIBLE and offered:
        state = 'feasible'
    else:
        state = 'open'
    attrs = [f'id={_quote(f"node:{inst.scope}:{node.name}")}',
             f'class="andor-node state-{state}"', f'label={_quote(node.name)}',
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
    state = ('solved' if solved else 'blocked' if failed is not None or away else
             'feasible' if offered else 'open')
    second = agent if cost is None else agent + _SEPARATOR + format_cost(cost)
    lines_of_label = [arc.name, second]
    if failed is not None and not solved:
        lines_of_label.append('failed' + (f': {failed[1]}' if failed[1] else ''))
    elif away and state == 'blocked':
        lines_of_label.append(f'{agent} away')
    failed_blocked = failed is not None and state == 'blocked'
    style = '"filled,bold,dashed"' if failed_blocked else '"filled,bold"'
    attrs = [f'id={_quote(f"hyperarc:{inst.scope}:{arc.name}")}',
             f'class="andor-arc state-{state} agent-{agent}"', 'shape=box',
             f'label={_quote(*lines_of_label)}', f'style={style}',
             f'color="{_BLOCKED_FRAME if failed_blocked else colours[agent]}"',
             f'fillcolor="{STATE_COLOURS[state]}"']
    if cost is None and state == 'open':
        attrs.append(f'fontcolor="{_OUT_OF_PLAY}"')
    return [f'    a{a} [{", ".join(attrs)}];', f'    a{a} -> n{arc.parent};',
            *(f'    n{c} -> a{a} [arrowhead=none];' for c in arc.children)]


# ----------------------------------------------------------------------------------------
# Reading it back: the instances and items a to_dot text draws, for a structured view.

@dataclass(slots=True)
class DrawnItem:
    """A node or hyper-arc as `to_dot` drew it."""

    kind: str                     # 'node' or 'hyperarc'
    scope: str
    name: str
    state: str                    # 'solved', 'feasible', 'consumed' or 'open'
    agent: Optional[str] = None   # hyper-arcs only
    cost: Optional[str] = None    # hyper-arcs only, as drawn; None: no remaining solution
    root: bool = False
    parent: Optional[str] = None  # hyper-arcs: the node they produce
    children: list[str] = field(default_factory=list)
    lower: Optional[str] = None   # refined hyper-arcs: the scope of their lower instance


@dataclass(slots=True)
class DrawnInstance:
    """One graph instance (cluster) as `to_dot` drew it."""

    scope: str
    active: bool
    items: list[DrawnItem] = field(default_factory=list)


_CLUSTER = re.compile(r'\s*subgraph cluster_(\d+) \{$')
_STATEMENT = re.compile(r'\s*([na]\d+) \[(.*)\];$')
_EDGE = re.compile(r'\s*([na]\d+) -> ([na]\d+)(?: \[(.*)\])?;$')
_SETTING = re.compile(r'\s*(id|class)=("(?:[^"\\]|\\.)*");$')
_ATTRIBUTE = re.compile(r'(\w+)=("(?:[^"\\]|\\.)*"|[^,\s]+)')
_UNESCAPE = re.compile(r'\\(.)')


def _unquote(value: str) -> list[str]:
    """The lines of a DOT string written by `_quote`."""
    if not value.startswith('"'):
        return [value]
    body = value[1:-1]
    lines, current, pos = [], [], 0
    for match in _UNESCAPE.finditer(body):
        current.append(body[pos:match.start()])
        if match.group(1) == 'n':
            lines.append(''.join(current))
            current = []
        else:
            current.append(match.group(1))
        pos = match.end()
    current.append(body[pos:])
    lines.append(''.join(current))
    return lines


def read_dot(text: str) -> list[DrawnInstance]:
    """The instances and items of a DOT text written by `to_dot`, in its order.

    Raises ValueError on text `to_dot` did not write (it reads only its own statements).
    """
    instances: list[DrawnInstance] = []
    by_id: dict[str, DrawnItem] = {}
    cluster_of: dict[str, DrawnInstance] = {}
    current: Optional[DrawnInstance] = None
    pending: dict[str, str] = {}
    for line in text.splitlines():
        if (match := _CLUSTER.match(line)) is not None:
            current, pending = None, {'cluster': f'cluster_{match.group(1)}'}
            continue
        if 'cluster' in pending and (match := _SETTING.match(line)) is not None:
            pending[match.group(1)] = _unquote(match.group(2))[0]
            if 'id' in pending and 'class' in pending:
                current = DrawnInstance(pending['id'].removeprefix('graph:'),
                                        pending['class'].split()[-1] == 'active')
                instances.append(current)
                cluster_of[pending['cluster']] = current
                pending = {}
            continue
        if (match := _EDGE.match(line)) is not None:
            source, target = by_id.get(match.group(1)), by_id.get(match.group(2))
            attrs = dict(_ATTRIBUTE.findall(match.group(3) or ''))
            if target is not None and 'ltail' in attrs:
                lower = cluster_of.get(attrs['ltail'])
                target.lower = lower.scope if lower is not None else None
            elif source is not None and target is not None:
                if target.kind == 'hyperarc':
                    target.children.append(source.name)
                else:
                    source.parent = target.name
            continue
        if (match := _STATEMENT.match(line)) is not None and current is not None:
            attrs = dict(_ATTRIBUTE.findall(match.group(2)))
            classes = _unquote(attrs.get('class', '""'))[0].split()
            label = _unquote(attrs.get('label', '""'))
            state = next((c[6:] for c in classes if c.startswith('state-')), 'open')
            kind = 'node' if match.group(1)[0] == 'n' else 'hyperarc'
            item = DrawnItem(kind, current.scope, label[0], state,
                             root=attrs.get('peripheries') == '2')
            if kind == 'hyperarc':
                item.agent = next((c[6:] for c in classes if c.startswith('agent-')), None)
                if len(label) > 1 and _SEPARATOR in label[1]:
                    item.cost = label[1].rsplit(_SEPARATOR, 1)[1]
            by_id[match.group(1)] = item
            current.items.append(item)
    if not instances and text.strip():
        raise ValueError('not a DOT text written by andor_planner: no graph instance in it')
    return instances


_ITEM_ID = re.compile(r'\s*([na]\d+)[ ;]')
_EDGE_ENDS = re.compile(r'\s*([na]\d+) -> ([na]\d+)')


def fold_inactive(text: str) -> tuple[str, int]:
    """A `to_dot` text without the clusters of inactive lower instances (nor the edges to
    their items), and how many were left out: a big hierarchy drawn with only what is
    active reads far better (the top graph is always active)."""
    out: list[str] = []
    dropped: set[str] = set()
    folded = 0
    block: Optional[list[str]] = None
    for line in text.splitlines():
        if block is None and _CLUSTER.match(line):
            block = [line]
            continue
        if block is not None:
            block.append(line)
            if line != '  }':
                continue
            if any(_SETTING.match(b) and 'andor-instance inactive' in b for b in block):
                folded += 1
                dropped.update(m.group(1) for b in block[1:]
                               if (m := _ITEM_ID.match(b)) is not None)
            else:
                out.extend(block)
            block = None
            continue
        out.append(line)
    if block is not None:
        out.extend(block)
    # The edges inside a folded cluster went with it; those from outside go now.
    out = [line for line in out
           if (m := _EDGE_ENDS.match(line)) is None
           or (m.group(1) not in dropped and m.group(2) not in dropped)]
    return '\n'.join(out) + '\n', folded
