"""~/graph and ~/graph_state: the task's structure and its items' states as documents, and
the dashboard's picture drawn from them (web/picture.py, no ROS, no DOT read back).

The documents must describe the hierarchy exactly as the core loaded it; the picture must
give every item the state the planner has; and no name, whatever it holds, may become an
attribute or markup in the DOT or the SVG the dashboard makes.
"""
from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import xml.etree.ElementTree as ET

import pytest

from andor_planner.core.documents import dumps
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.graph_document import (graph_document, graph_state_document,
                                               SCHEMA_GRAPH, SCHEMA_GRAPH_STATE)
from andor_planner.core.planner import FEASIBLE, HYPERARC, NODE, Planner, SOLVED
from andor_planner.web.picture import draw, fold, picture_dot, read_documents

from planner_snapshots import blocked_and_away

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EXAMPLE = os.path.join(ROOT, 'graphs', 'TableAssembly.txt')
LEG1 = 'TableAssembly:h1:ConnectLegPlate'
LEG2 = 'TableAssembly:h2:ConnectLegPlate'
SVG = '{http://www.w3.org/2000/svg}'


def wire(doc: dict) -> dict:
    """A document as a subscriber gets it: through its JSON text."""
    return json.loads(dumps(doc))


def documents(planner: Planner) -> tuple[dict, dict]:
    return wire(graph_document(planner)), wire(graph_state_document(planner))


def needs_graphviz() -> None:
    if shutil.which('dot') is None:
        if os.environ.get('CI'):
            pytest.fail('Graphviz (dot) is not installed; .ci/run installs it')
        pytest.skip('Graphviz is not installed: apt-get install graphviz')


def test_the_shipped_example_as_a_graph_document():
    planner = Planner(load_graph(EXAMPLE))
    doc = wire(graph_document(planner))
    assert doc['schema'] == SCHEMA_GRAPH == 'andor_planner/graph/1'
    assert doc['graph'] == 'TableAssembly' and doc['human'] == 'human'
    assert doc['content_hash'] == planner.graph.content_hash
    assert set(doc['agents']) == {'human', 'robot'}
    assert [(i['scope'], i['upper'], i['depth']) for i in doc['instances']] == [
        ('TableAssembly', None, 0),
        (LEG1, {'graph': 'TableAssembly', 'arc': 'h1'}, 1),
        (LEG2, {'graph': 'TableAssembly', 'arc': 'h2'}, 1)]
    top, leg1 = doc['instances'][0], doc['instances'][1]
    names = top['nodes']
    assert names[top['root']] == 'Table_FinalPose'
    assert {names[n] for n in top['leaves']} == {
        'Plate_initialPose', 'Leg1_initialPose', 'Leg2_initialPose'}
    arcs = {a['name']: a for a in top['arcs']}
    # An arc's ends are numbers into its own instance's nodes.
    assert names[arcs['h0']['parent']] == 'Plate_assemblyPose'
    assert [names[c] for c in arcs['h0']['children']] == ['Plate_initialPose']
    assert (arcs['h0']['agent'], arcs['h0']['cost'], arcs['h0']['refinement']) == (
        'robot', 1, None)
    assert arcs['h1']['refinement'] == LEG1 and arcs['h2']['refinement'] == LEG2
    leg1_arcs = {a['name']: a for a in leg1['arcs']}
    assert leg1_arcs['h5_human']['agent'] == 'human'
    assert leg1['nodes'][leg1['root']] == 'Leg_Plate_Connected'


def test_the_document_is_the_loaded_hierarchy_item_for_item(tmp_path):
    """A refined graph three levels deep (the generator's hierarchical table): every
    instance, node and arc of the core, in id order, with its ends, agent and refinement."""
    top = write_table(str(tmp_path), 4, hierarchical=True)
    planner = Planner(load_graph(top))
    g = planner.graph
    doc = wire(graph_document(planner))
    assert len(doc['instances']) == len(g.instances) > 1
    for inst, drawn in zip(g.instances, doc['instances']):
        assert drawn['scope'] == inst.scope and drawn['name'] == inst.name
        assert drawn['nodes'] == [g.nodes[n].name for n in inst.nodes]
        assert drawn['root'] + inst.nodes.start == inst.root
        assert [n + inst.nodes.start for n in drawn['leaves']] == list(inst.leaves)
        upper = None if inst.upper_arc is None else g.arcs[inst.upper_arc]
        assert drawn['upper'] == (None if upper is None else {
            'graph': g.instances[upper.instance].scope, 'arc': upper.name})
        for a, arc in zip(inst.arcs, drawn['arcs']):
            core = g.arcs[a]
            assert arc['name'] == core.name and arc['agent'] == planner.arc_agent[a]
            assert arc['parent'] + inst.nodes.start == core.parent
            assert [c + inst.nodes.start for c in arc['children']] == list(core.children)
            assert arc['refinement'] == (None if core.lower is None
                                         else g.instances[core.lower].scope)


def _planner_states(planner: Planner) -> dict[tuple[str, str, str], str]:
    """Every item's state, asked of the planner one by one (as core/dot.py's did)."""
    g = planner.graph
    offered_nodes = set(planner.feasible_node_ids())
    offered_arcs = set(planner.feasible_arc_ids())
    states = {}
    for node in g.nodes:
        scope = g.instances[node.instance].scope
        states[NODE, scope, node.name] = (
            'consumed' if planner.consumer(node.id) is not None else
            'solved' if planner.node_status(node.id) == SOLVED else
            'feasible' if planner.node_status(node.id) == FEASIBLE and node.id in offered_nodes
            else 'open')
    for arc in g.arcs:
        scope = g.instances[arc.instance].scope
        states[HYPERARC, scope, arc.name] = (
            'solved' if planner.arc_solved(arc.id) else
            'feasible' if arc.id in offered_arcs else 'open')
    return states


@pytest.mark.parametrize('hierarchical', [False, True])
def test_the_picture_gives_every_item_the_planners_state_agent_and_cost(
        tmp_path, hierarchical):
    top = write_table(str(tmp_path), 3, hierarchical)
    planner = Planner(load_graph(top))
    structure = wire(graph_document(planner))
    for _ in range(7):
        item, _cost = min(planner.feasible(), key=lambda pair: (pair[1] is None, pair[1]))
        assert planner.report(item.kind, item.name, item.scope).accepted
        state = wire(graph_state_document(planner))
        assert state['schema'] == SCHEMA_GRAPH_STATE and state['revision'] == planner.revision
        drawn = read_documents(structure, state)      # the structure was built once
        g = planner.graph
        assert [(i.scope, i.active) for i in drawn] == [
            (inst.scope, planner.instance_active(inst.id)) for inst in g.instances]
        items = {(it.kind, it.scope, it.name): it for inst in drawn for it in inst.items}
        assert {key: it.state for key, it in items.items()} == _planner_states(planner)
        for arc in g.arcs:
            it = items[HYPERARC, g.instances[arc.instance].scope, arc.name]
            cost = planner.arc_cost(arc.id)
            assert it.agent == planner.arc_agent[arc.id]
            assert it.cost == (None if cost is None else f'{float(cost):g}')
            assert it.parent == g.nodes[arc.parent].name
            assert it.children == [g.nodes[c].name for c in arc.children]
            assert it.lower == (None if arc.lower is None else g.instances[arc.lower].scope)


def test_blocked_arcs_and_absent_agents_are_in_the_state():
    planner = blocked_and_away()
    structure, state = documents(planner)
    assert state['away'] == ['human']
    items = {(it.scope, it.name): it for inst in read_documents(structure, state)
             for it in inst.items}
    assert (items[LEG1, 'h2'].state, items[LEG1, 'h2'].failed) == ('blocked', 'grasp slipped')
    assert items[LEG1, 'h5_human'].state == 'blocked' and items[LEG1, 'h5_human'].failed is None
    needs_graphviz()
    svg = ET.fromstring(draw(structure, state, 'graphviz').svg)
    groups = {g.get('id'): g for g in svg.iter(f'{SVG}g') if g.get('id')}
    texts = [t.text for t in groups[f'hyperarc:{LEG1}:h2'].iter(f'{SVG}text')]
    assert texts == ['h2', 'robot', 'failed: grasp slipped']
    assert [t.text for t in groups[f'hyperarc:{LEG1}:h5_human'].iter(f'{SVG}text')][-1] == \
        'human away'


def test_documents_that_do_not_fit_their_schema_are_refused():
    planner = Planner(load_graph(EXAMPLE))
    structure, state = documents(planner)
    assert draw(structure, state).items == 29
    other = copy.deepcopy(state)
    other['content_hash'] = 'another graph'
    bad = [({'schema': 'x'}, state), (structure, {'schema': 'x'}), (structure, other),
           (structure, dict(state, nodes=state['nodes'][:-1])),
           (structure, dict(state, failed=[[99, 'robot', 'r']])),
           (structure, dict(state, costs=['4'] * len(state['costs']))),
           ('digraph x { a -> b; }', state)]
    broken = copy.deepcopy(structure)
    broken['instances'][0]['arcs'][0]['parent'] = 1000
    bad.append((broken, state))
    broken = copy.deepcopy(structure)
    broken['instances'][0]['nodes'][0] = {'html': '<b>'}
    bad.append((broken, state))
    for graph, graph_state in bad:
        picture = draw(graph, graph_state)
        assert picture.layout == 'structured' and picture.instances == [] and \
            'could not be read' in picture.note, (graph, picture.note)


def test_folding_leaves_out_the_inactive_lower_graphs(tmp_path):
    top = write_table(str(tmp_path), 3, hierarchical=True)
    planner = Planner(load_graph(top))
    lower = [i.scope for i in planner.graph.instances[1:]]
    structure = wire(graph_document(planner))

    def drawn(instances) -> str:
        return picture_dot(fold(instances), ['robot', 'human'], 'human', set())

    instances = read_documents(structure, wire(graph_state_document(planner)))
    assert [i.scope for i in fold(instances)] == ['TableAssembly']
    text = drawn(instances)
    assert 'refines' not in text and not any(scope in text for scope in lower)
    while not planner.instance_active(1):
        item, _ = min(planner.feasible(), key=lambda pair: (pair[1], pair[0].kind != 'node'))
        assert planner.report(item.kind, item.name, item.scope).accepted
    instances = read_documents(structure, wire(graph_state_document(planner)))
    assert [i.scope for i in fold(instances)] == ['TableAssembly', lower[0]]
    assert drawn(instances).count('refines') == 1
    picture = draw(structure, wire(graph_state_document(planner)), fold_inactive='always')
    if picture.layout == 'graphviz':
        assert '2 inactive lower graphs left out' in picture.note
    never = draw(structure, wire(graph_state_document(planner)), 'structured',
                 fold_inactive='never')
    assert [i['scope'] for i in never.instances] == ['TableAssembly', *lower]


#: Names a graph file may hold that mean something to DOT, XML, HTML or a browser.
CRAFTED = ['x"];evil[URL="javascript:alert(1)"', '<script>alert(1)</script>',
           'javascript:alert(2)', 'a\\N\\G\\l', '&lt;b&gt;', "o'k<img/src=x/onerror=alert(3)>"]


def _crafted_structure(tmp_path) -> tuple[dict, dict]:
    """The shipped example's structure with every node and arc renamed to a crafted name
    (a document as any DDS participant could publish it)."""
    planner = Planner(load_graph(EXAMPLE))
    structure, state = documents(planner)
    n = 0
    for inst in structure['instances']:
        inst['nodes'] = [f'{CRAFTED[(n + i) % len(CRAFTED)]}#{n + i}'
                         for i, _ in enumerate(inst['nodes'])]
        n += len(inst['nodes'])
        for arc in inst['arcs']:
            arc['name'] = f'{CRAFTED[n % len(CRAFTED)]}#{n}'
            n += 1
        inst['scope'] = 'scope " URL="javascript:alert(4)' + inst['scope']
    for inst in structure['instances']:
        for arc in inst['arcs']:
            if arc['refinement'] is not None:
                arc['refinement'] = 'scope " URL="javascript:alert(4)' + arc['refinement']
    structure['agents'] = ['robot', 'hu<b>man"</b>']
    structure['human'] = 'hu<b>man"</b>'
    for inst in structure['instances']:
        for arc in inst['arcs']:
            if arc['agent'] == 'human':
                arc['agent'] = 'hu<b>man"</b>'
    return structure, state


def test_a_crafted_name_cannot_make_an_attribute_or_markup(tmp_path):
    structure, state = _crafted_structure(tmp_path)
    instances = read_documents(structure, state)
    dot = picture_dot(instances, structure['agents'], structure['human'], set())
    # Every name is inside one quoted DOT string: no statement has an attribute the
    # dashboard did not write, and no URL or href at all.
    assert 'URL=' not in dot.replace('URL=\\"', '') and 'href' not in dot.lower()
    needs_graphviz()
    picture = draw(structure, state, 'graphviz', fold_inactive='never')
    assert picture.layout == 'graphviz', picture.note
    svg = ET.fromstring(picture.svg)          # well-formed XML: nothing broke out
    elements = list(svg.iter())
    tags = {e.tag.removeprefix(SVG) for e in elements}
    assert tags <= {'svg', 'g', 'title', 'text', 'ellipse', 'polygon', 'path', 'polyline'}, tags
    for element in elements:
        assert not {a for a in element.attrib if 'href' in a or a.startswith('on')}, \
            element.attrib
    assert '<a ' not in picture.svg and 'xlink:href' not in picture.svg
    # And the names are drawn as written, text and ids alike.
    drawn_text = {t.text for t in svg.iter(f'{SVG}text')}
    ids = {g.get('id') for g in svg.iter(f'{SVG}g')}
    for inst in structure['instances']:
        for name in inst['nodes']:
            assert name in drawn_text, name
            assert f'node:{inst["scope"]}:{name}' in ids
    assert "hu<b>man\"</b>'s hyper-arc" in {t.text for t in svg.iter(f'{SVG}text')} | {
        ''.join(g.itertext()) for g in svg.iter(f'{SVG}text')}


def test_graphviz_reads_the_crafted_dot_without_a_complaint(tmp_path):
    structure, state = _crafted_structure(tmp_path)
    needs_graphviz()
    dot = picture_dot(read_documents(structure, state), structure['agents'],
                      structure['human'], set())
    out = subprocess.run(['dot', '-Tsvg'], input=dot, capture_output=True, text=True,
                         timeout=120, check=True)
    assert 'Warning' not in out.stderr and 'Error' not in out.stderr, out.stderr
