"""The picture of the task, drawn from the planner's structure and state documents.

`draw` takes ``~/graph`` (the hierarchy, core/graph_document.py) and ``~/graph_state`` (the
state of every item in it) and makes what the page shows: an SVG laid out by Graphviz's
``dot`` from a DOT text written here (when Graphviz is installed and the graph is not too
big for a picture), else the instances and items as nested sections with state badges.
Either way the result says which it is and why.

The documents come from the DDS network, where any participant may publish: they are
read as data and checked, and every name goes into the DOT as an escaped string (labels,
ids). No attribute here comes from a document except those strings, and none is a URL:
the page makes its links itself.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import functools
import re
import shutil
import subprocess
from typing import Any, Optional

from ..core.costs import format_cost
from ..core.dot import (BLOCKED_FRAME, colours_of, HEADER, INACTIVE_COLOUR, legend,
                        OUT_OF_PLAY_COLOUR, quote, SEPARATOR, STATE_COLOURS)
from ..core.graph_document import ARC_STATES, NODE_STATES, SCHEMA_GRAPH, SCHEMA_GRAPH_STATE

LAYOUTS = ('auto', 'graphviz', 'structured')
FOLDS = ('auto', 'always', 'never')
#: fold_inactive:=auto folds the inactive lower graphs of hierarchies bigger than this.
FOLD_ABOVE_INSTANCES = 12
#: A layout that takes longer than this is abandoned for the structured view.
DOT_TIMEOUT = 60.0


class DocumentError(ValueError):
    """A graph or graph_state document that is not what its schema says."""


@dataclass(slots=True)
class DrawnItem:
    """A node or hyper-arc as the picture shows it."""

    kind: str                     # 'node' or 'hyperarc'
    scope: str
    name: str
    state: str                    # 'solved', 'feasible', 'consumed', 'blocked' or 'open'
    agent: Optional[str] = None   # hyper-arcs only
    cost: Optional[str] = None    # hyper-arcs only, as drawn; None: no remaining solution
    root: bool = False
    parent: Optional[str] = None  # hyper-arcs: the node they produce
    children: list[str] = field(default_factory=list)
    lower: Optional[str] = None   # refined hyper-arcs: the scope of their lower instance
    failed: Optional[str] = None  # hyper-arcs blocked by failures: the last reason


@dataclass(slots=True)
class DrawnInstance:
    """One graph instance as the picture shows it."""

    scope: str
    active: bool
    items: list[DrawnItem] = field(default_factory=list)


@dataclass(frozen=True, slots=True)
class Picture:
    """What the page draws: ``layout`` is 'graphviz' (``svg`` set) or 'structured'
    (``instances`` set); ``note`` says which and why, in a sentence."""

    layout: str
    note: str
    items: int
    svg: Optional[str] = None
    instances: Optional[list[dict]] = None

    def as_json(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------------------------------
# reading the documents

def _text(value: Any, what: str) -> str:
    if not isinstance(value, str):
        raise DocumentError(f'{what} is not a string')
    return value


def _list(value: Any, what: str) -> list:
    if not isinstance(value, list):
        raise DocumentError(f'{what} is not a list')
    return value


def _number(value: Any, size: int, what: str) -> int:
    if type(value) is not int or not 0 <= value < size:     # noqa: E721 - bool is no number
        raise DocumentError(f'{what} is not a number below {size}')
    return value


def _cost(value: Any) -> Optional[str]:
    if value is None:
        return None
    if type(value) not in (int, float):     # noqa: E721 - bool is no cost
        raise DocumentError('an arc cost is not a number')
    return format_cost(value)


def _check_schemas(graph: Any, state: Any) -> None:
    if not isinstance(graph, dict) or graph.get('schema') != SCHEMA_GRAPH:
        raise DocumentError(f'~/graph is not an {SCHEMA_GRAPH} document')
    if not isinstance(state, dict) or state.get('schema') != SCHEMA_GRAPH_STATE:
        raise DocumentError(f'~/graph_state is not an {SCHEMA_GRAPH_STATE} document')
    if state.get('content_hash') != graph.get('content_hash'):
        raise DocumentError('~/graph_state is of another graph than ~/graph')


class _States:
    """A graph_state document's letters and costs, taken item by item in document order."""

    def __init__(self, state: dict):
        self._nodes = iter(_text(state.get('nodes'), 'the node states'))
        self._arcs = iter(_text(state.get('arcs'), 'the arc states'))
        self._costs = iter(_list(state.get('costs'), 'the arc costs'))

    @staticmethod
    def _next(values):
        for value in values:
            return value
        raise DocumentError('there are fewer states than items')

    def node(self) -> str:
        return NODE_STATES.get(self._next(self._nodes), 'open')

    def arc(self) -> tuple[str, Optional[str]]:
        """The next arc's state word and its cost as drawn."""
        return ARC_STATES.get(self._next(self._arcs), 'open'), _cost(self._next(self._costs))

    def check_all_taken(self) -> None:
        for rest in (self._nodes, self._arcs, self._costs):
            if next(rest, self) is not self:
                raise DocumentError('there are more states than items')


def _arc_item(scope: str, arc: Any, names: list[str], states: _States) -> DrawnItem:
    if not isinstance(arc, dict):
        raise DocumentError('an arc is not an object')
    state, cost = states.arc()
    lower = arc.get('refinement')
    return DrawnItem('hyperarc', scope, _text(arc.get('name'), 'an arc name'), state,
                     agent=_text(arc.get('agent'), 'an agent'), cost=cost,
                     parent=names[_number(arc.get('parent'), len(names), 'a parent')],
                     children=[names[_number(c, len(names), 'a child')]
                               for c in _list(arc.get('children'), 'the children')],
                     lower=None if lower is None else _text(lower, 'a refinement'))


def _instance(inst: Any, active: bool, states: _States) -> DrawnInstance:
    if not isinstance(inst, dict):
        raise DocumentError('an instance is not an object')
    drawn = DrawnInstance(_text(inst.get('scope'), 'a scope'), active)
    names = [_text(name, 'a node name') for name in _list(inst.get('nodes'), 'the nodes')]
    root = _number(inst.get('root'), len(names), 'a root')
    drawn.items = [DrawnItem('node', drawn.scope, name, states.node(), root=n == root)
                   for n, name in enumerate(names)]
    drawn.items += [_arc_item(drawn.scope, arc, names, states)
                    for arc in _list(inst.get('arcs'), 'the arcs')]
    return drawn


def read_documents(graph: Any, state: Any) -> list[DrawnInstance]:
    """The instances and items of a graph document in the states a graph_state document
    of the same graph gives them. Raises DocumentError on documents that do not match
    their schemas or each other."""
    _check_schemas(graph, state)
    raw = _list(graph.get('instances'), 'the instances')
    inactive = {_number(i, len(raw), 'an inactive instance')
                for i in _list(state.get('inactive'), 'the inactive instances')}
    states = _States(state)
    instances = [_instance(inst, i not in inactive, states) for i, inst in enumerate(raw)]
    states.check_all_taken()
    arcs = [item for inst in instances for item in inst.items if item.kind == 'hyperarc']
    for failure in _list(state.get('failed'), 'the failures'):
        number, _agent, reason = _list(failure, 'a failure')
        arcs[_number(number, len(arcs), 'a failed arc')].failed = _text(
            reason, 'a failure reason')
    return instances


# ----------------------------------------------------------------------------------------
# the DOT the page's picture is laid out from

#: An agent's name as a class word (``agent-robot``): anything else becomes ``_``.
_CLASS_UNSAFE = re.compile(r'[^A-Za-z0-9_-]')


def picture_dot(instances: list[DrawnInstance], agents: list[str], human: str,
                away: set[str]) -> str:
    """The DOT text of the instances: one cluster each, items with ids ``node:<scope>:<name>``
    and state classes, as core/dot.py draws them, every name an escaped string."""
    colours = colours_of([*agents, *(i.agent for inst in instances for i in inst.items
                                     if i.agent is not None)], human)
    lines = list(HEADER)
    node_id: dict[tuple[str, str], str] = {}
    refined: list[tuple[str, str]] = []       # (lower scope, arc's DOT id)
    roots: dict[str, str] = {}
    cluster: dict[str, int] = {}
    count = 0
    for c, inst in enumerate(instances):
        cluster[inst.scope] = c
        lines += [f'  subgraph cluster_{c} {{', f'    id={quote("graph:" + inst.scope)};',
                  f'    class="andor-instance {"active" if inst.active else "inactive"}";',
                  f'    label={quote(inst.scope + ("" if inst.active else " (inactive)"))};']
        if not inst.active:
            lines.append(f'    style=dashed; color="{INACTIVE_COLOUR}"; '
                         f'fontcolor="{INACTIVE_COLOUR}";')
        edges = []
        for item in inst.items:
            count += 1
            dot_id = f'{"n" if item.kind == "node" else "a"}{count}'
            if item.kind == 'node':
                node_id[inst.scope, item.name] = dot_id
                if item.root:
                    roots.setdefault(inst.scope, dot_id)
                lines.append(f'    {dot_id} [{_node_attributes(item)}];')
                continue
            lines.append(f'    {dot_id} [{_arc_attributes(item, colours, away)}];')
            edges.append(f'    {dot_id} -> {node_id[inst.scope, item.parent]};')
            edges += [f'    {node_id[inst.scope, child]} -> {dot_id} [arrowhead=none];'
                      for child in item.children]
            if item.lower is not None:
                refined.append((item.lower, dot_id))
        lines += edges
        lines.append('  }')
    for lower, arc in refined:
        if lower in roots:      # not when the lower instance is folded away
            lines.append(f'  {roots[lower]} -> {arc} [style=dashed, '
                         f'ltail=cluster_{cluster[lower]}, label="refines"];')
    lines.append(legend(colours))
    lines.append('}')
    return '\n'.join(lines) + '\n'


def _node_attributes(item: DrawnItem) -> str:
    attrs = [f'id={quote(f"node:{item.scope}:{item.name}")}',
             f'class="andor-node state-{item.state}"', f'label={quote(item.name)}',
             f'style=filled, fillcolor="{STATE_COLOURS[item.state]}"']
    if item.root:
        attrs.append('peripheries=2')
    return ', '.join(attrs)


def _arc_attributes(item: DrawnItem, colours: dict[str, str], away: set[str]) -> str:
    agent = item.agent or ''
    second = agent if item.cost is None else agent + SEPARATOR + item.cost
    label = [item.name, second]
    failed_blocked = item.failed is not None and item.state == 'blocked'
    if failed_blocked:
        label.append('failed' + (f': {item.failed}' if item.failed else ''))
    elif item.state == 'blocked' and agent in away:
        label.append(f'{agent} away')
    style = '"filled,bold,dashed"' if failed_blocked else '"filled,bold"'
    attrs = [f'id={quote(f"hyperarc:{item.scope}:{item.name}")}',
             f'class="andor-arc state-{item.state} agent-{_CLASS_UNSAFE.sub("_", agent)}"',
             'shape=box', f'label={quote(*label)}', f'style={style}',
             f'color="{BLOCKED_FRAME if failed_blocked else colours[agent]}"',
             f'fillcolor="{STATE_COLOURS[item.state]}"']
    if item.cost is None and item.state == 'open':
        attrs.append(f'fontcolor="{OUT_OF_PLAY_COLOUR}"')
    return ', '.join(attrs)


def fold(instances: list[DrawnInstance]) -> list[DrawnInstance]:
    """The instances without the inactive lower ones (the top graph always stays)."""
    return [inst for n, inst in enumerate(instances) if n == 0 or inst.active]


# ----------------------------------------------------------------------------------------
# Graphviz

@functools.lru_cache(maxsize=1)
def graphviz_version() -> Optional[str]:
    """Graphviz's version (``2.43.0``) when its ``dot`` is on PATH, else None."""
    dot = shutil.which('dot')
    if dot is None:
        return None
    try:
        out = subprocess.run([dot, '-V'], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    words = out.stderr.split()
    # "dot - graphviz version 2.43.0 (0)"
    return words[words.index('version') + 1] if 'version' in words[:-1] else 'unknown'


def render_svg(dot_text: str, timeout: float = DOT_TIMEOUT) -> str:
    """``dot -Tsvg`` of the text: the <svg> element alone (no XML prolog, no doctype), ready
    to be put into a page. Raises OSError or subprocess.SubprocessError when Graphviz fails."""
    out = subprocess.run(['dot', '-Tsvg'], input=dot_text.encode('utf-8'),
                         capture_output=True, timeout=timeout, check=True)
    svg = out.stdout.decode('utf-8', errors='replace')
    return svg[svg.find('<svg'):]


def _why_not_graphviz(layout: str, version: Optional[str], items: int,
                      max_items: int) -> Optional[str]:
    """Why the picture is the structured view, or None when Graphviz may lay it out."""
    if layout == 'structured':
        return 'structured view (the dashboard runs with layout:=structured)'
    if version is None:
        return ('structured view: Graphviz is not installed where the dashboard runs '
                '(apt-get install graphviz gives the picture)')
    if items > max_items:
        return (f'structured view: {items} items is more than max_picture_items '
                f'({max_items}) for a picture')
    return None


def _laid_out(dot_text: str) -> tuple[Optional[str], str]:
    """Graphviz's SVG of the text, or None and why not."""
    try:
        return render_svg(dot_text), ''
    except (OSError, subprocess.SubprocessError) as err:
        detail = getattr(err, 'stderr', b'') or b''
        return None, (f'structured view: Graphviz failed ({type(err).__name__}'
                      f'{": " + detail.decode(errors="replace").strip() if detail else ""})')


def draw(graph: Any, state: Any, layout: str = 'auto', max_items: int = 3000,
         fold_inactive: str = 'auto') -> Picture:
    """The picture of one ``~/graph`` document in the state of one ``~/graph_state``, laid
    out as `layout` asks where it can be; `fold_inactive` says whether a Graphviz picture
    leaves out the inactive lower graphs ('auto': in hierarchies of more than
    FOLD_ABOVE_INSTANCES instances)."""
    if layout not in LAYOUTS:
        raise ValueError(f'layout must be one of {", ".join(LAYOUTS)}, not {layout!r}')
    if fold_inactive not in FOLDS:
        raise ValueError(f'fold must be one of {", ".join(FOLDS)}, not {fold_inactive!r}')
    try:
        instances = read_documents(graph, state)
        agents = [_text(a, 'an agent') for a in _list(graph.get('agents'), 'the agents')]
        human = _text(graph.get('human'), 'the human')
        away = {_text(a, 'an agent') for a in _list(state.get('away'), 'the absent agents')}
    except (DocumentError, KeyError, TypeError, ValueError) as err:
        return Picture('structured', f'the planner\'s graph could not be read: {err}', 0,
                       instances=[])
    items = sum(len(instance.items) for instance in instances)
    drawn = instances
    if fold_inactive == 'always' or (fold_inactive == 'auto'
                                     and len(instances) > FOLD_ABOVE_INSTANCES):
        drawn = fold(instances)
    folded = len(instances) - len(drawn)
    version = graphviz_version()
    note = _why_not_graphviz(layout, version, sum(len(i.items) for i in drawn), max_items)
    if note is None:
        svg, note = _laid_out(picture_dot(drawn, agents, human, away))
        if svg is not None:
            note = f'laid out by Graphviz dot {version}'
            if folded:
                note += (f'; {folded} inactive lower graph{"s" if folded > 1 else ""} left out '
                         '(fold_inactive:=never draws them)')
            return Picture('graphviz', note, items, svg=svg)
    return Picture('structured', note, items,
                   instances=[asdict(instance) for instance in instances])
