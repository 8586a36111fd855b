"""SPEC 6 (~/graph_dot): the DOT of a state, rendered by Graphviz as a user sees it.

The picture is checked through the SVG that ``dot -Tsvg`` makes of it: the lines of every
label are separate text lines (no literal ``\\n``), colours and the legend are there, and
each item's group carries its id and state class. (Nothing reads the DOT back: the
dashboard draws from ~/graph and ~/graph_state, test_graph_document.py.)
"""
from __future__ import annotations

import os
import shutil
import subprocess
import xml.etree.ElementTree as ET

import pytest

from andor_planner.core.dot import STATE_COLOURS, to_dot
from andor_planner.core.graph import load_graph
from andor_planner.core.planner import HYPERARC, NODE, Planner

from planner_snapshots import blocked_and_away, write_file

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EXAMPLE = os.path.join(ROOT, 'graphs', 'TableAssembly.txt')
LEG1 = 'TableAssembly:h1:ConnectLegPlate'
SVG = '{http://www.w3.org/2000/svg}'


def render_svg(dot_text: str) -> ET.Element:
    """The SVG Graphviz makes of the text (skipped without Graphviz, failed in CI)."""
    if shutil.which('dot') is None:
        if os.environ.get('CI'):
            pytest.fail('Graphviz (dot) is not installed; .ci/run installs it')
        pytest.skip('Graphviz is not installed: apt-get install graphviz')
    out = subprocess.run(['dot', '-Tsvg'], input=dot_text, capture_output=True, text=True,
                         timeout=120, check=True)
    assert 'Warning' not in out.stderr and 'Error' not in out.stderr, out.stderr
    return ET.fromstring(out.stdout)


def groups(svg: ET.Element) -> dict[str, ET.Element]:
    return {g.get('id'): g for g in svg.iter(f'{SVG}g') if g.get('id')}


def texts(group: ET.Element) -> list[str]:
    return [t.text or '' for t in group.iter(f'{SVG}text')]


def played(path: str = EXAMPLE) -> Planner:
    """The shipped example after the plate is placed and leg 1 is connected."""
    planner = Planner(load_graph(path))
    for kind, name, scope in [(NODE, 'Plate_initialPose', None),
                              (NODE, 'Leg1_initialPose', None),
                              (NODE, 'Leg2_initialPose', None), (HYPERARC, 'h0', None),
                              (NODE, 'Plate_assemblyPose', None), (HYPERARC, 'h2', LEG1)]:
        assert planner.report(kind, name, scope).accepted, name
    return planner


def test_labels_render_as_separate_lines_with_agent_and_cost():
    planner = Planner(load_graph(EXAMPLE))
    svg = render_svg(to_dot(planner))
    drawn = groups(svg)
    every_text = [t for g in drawn.values() for t in texts(g)]
    assert not [t for t in every_text if '\\' in t], 'a label shows a literal backslash'
    assert texts(drawn['hyperarc:TableAssembly:h3']) == ['h3', 'robot \u00b7 4']
    assert texts(drawn[f'hyperarc:{LEG1}:h5_human']) == ['h5_human', 'human \u00b7 8']
    assert texts(drawn['node:TableAssembly:Table_FinalPose']) == ['Table_FinalPose']
    # The clusters are labelled with their scopes, inactive ones said to be so.
    assert texts(drawn['graph:TableAssembly']) == ['TableAssembly']
    assert texts(drawn[f'graph:{LEG1}']) == [f'{LEG1} (inactive)']


def test_the_svg_marks_states_with_colours_and_classes():
    svg = render_svg(to_dot(played()))
    drawn = groups(svg)

    def fill(item_id: str) -> str:
        shape = next(e for e in drawn[item_id] if e.tag in (f'{SVG}ellipse', f'{SVG}polygon'))
        return shape.get('fill')

    assert 'state-solved' in drawn['node:TableAssembly:Plate_assemblyPose'].get('class')
    assert fill('node:TableAssembly:Plate_assemblyPose') == STATE_COLOURS['solved']
    assert 'state-solved' in drawn[f'hyperarc:{LEG1}:h2'].get('class')
    # h2 consumed the lower graph's leaves; its parent now waits for perception.
    assert fill(f'node:{LEG1}:Plate') == STATE_COLOURS['consumed']
    assert 'state-feasible' in drawn[f'node:{LEG1}:Leg_Plate_Connected'].get('class')
    assert fill(f'node:{LEG1}:Leg_Plate_Connected') == STATE_COLOURS['feasible']
    assert 'agent-human' in drawn[f'hyperarc:{LEG1}:h4_human'].get('class')
    assert 'andor-instance active' in drawn[f'graph:{LEG1}'].get('class')
    assert 'inactive' in drawn['graph:TableAssembly:h2:ConnectLegPlate'].get('class')


def test_the_legend_explains_every_colour():
    legend = ' '.join(texts(groups(render_svg(to_dot(Planner(load_graph(EXAMPLE)))))['legend']))
    for meaning in ('solved', 'feasible (offered now)', 'consumed', 'not yet',
                    "robot's hyper-arc", "human's hyper-arc",
                    'dashed grey frame: lower graph not active'):
        assert meaning in legend, legend


def test_names_with_quotes_and_backslashes_are_drawn_as_written(tmp_path):
    path = write_file(tmp_path, 'Odd.txt', '''
        Odd 2 r"oot
        r"oot 0
        a\\b 1
        h"1\\n 1 r"oot 1 -
        a\\b
    ''')
    planner = Planner(load_graph(path))
    drawn = groups(render_svg(to_dot(planner)))
    assert texts(drawn['node:Odd:r"oot']) == ['r"oot']
    assert texts(drawn['node:Odd:a\\b']) == ['a\\b']
    assert texts(drawn['hyperarc:Odd:h"1\\n'])[0] == 'h"1\\n'


def test_blocked_arcs_and_absent_agents_are_drawn_as_such():
    planner = blocked_and_away()
    drawn = groups(render_svg(to_dot(planner)))
    failed = drawn[f'hyperarc:{LEG1}:h2']
    assert 'state-blocked' in failed.get('class')
    assert texts(failed) == ['h2', 'robot', 'failed: grasp slipped']
    away = drawn[f'hyperarc:{LEG1}:h5_human']
    assert 'state-blocked' in away.get('class') and texts(away)[-1] == 'human away'
    shape = next(e for e in failed if e.tag == f'{SVG}polygon')
    assert shape.get('fill') == STATE_COLOURS['blocked']
    assert shape.get('stroke-dasharray'), 'a dashed frame'
