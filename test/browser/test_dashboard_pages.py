"""The dashboard in a real browser: headless Chromium (Debian's) driven by Selenium.

The planner and the dashboard run as processes; a watcher node in this process sees what
the planner publishes, and reports like perception. The tests read the pages as a person
would: what is listed, what the buttons do, what the picture marks. They also measure the
time from the planner's publication (the DDS source timestamp of ~/feasible) to the page's
update (the browser's clock, when the page changed its DOM), print it, and write
screenshots (see dashboard_harness.save_screenshot).
"""
from __future__ import annotations

import os
import re
import shutil
import statistics

import pytest

from andor_planner.core.generate import write_table

from dashboard_harness import (chromium, missing, open_stuck_details, page_revision,
                               post_json, save_screenshot, wait_page_revision, wait_until)

LEG1 = 'TableAssembly:h1:ConnectLegPlate'
#: Selenium's By.ID, spelled out so that this module imports without selenium (the tests
#: then skip, or fail in CI, in dashboard_harness.chromium).
BY_ID = 'id'
LEAVES = ('Plate_initialPose', 'Leg1_initialPose', 'Leg2_initialPose')


def text(driver, element_id: str) -> str:
    return driver.find_element(BY_ID, element_id).text


def feasible_rows(driver) -> list[list[str]]:
    return driver.execute_script(
        "return [...document.querySelectorAll('#feasible li[data-name]')].map(li => "
        "[li.dataset.kind, li.dataset.graph, li.dataset.name, "
        "li.querySelector('.cost').textContent]);")


def expected_rows(feasible: dict) -> list[list[str]]:
    return [[i['kind'], i['graph'], i['name'],
             'no solution' if i['cost'] is None else f'cost {i["cost"]}']
            for i in feasible['feasible']]


def svg_classes(driver, item_id: str) -> list[str]:
    return driver.execute_script(
        'const node = document.getElementById(arguments[0]);'
        'return node ? [...node.classList] : [];', item_id)


def graphviz_expected() -> bool:
    if shutil.which('dot') is None:
        if os.environ.get('CI'):
            missing('graphviz')
        return False
    return True


def start(cell, *planner_parameters: str, dashboard: tuple[str, ...] = ()) -> None:
    cell.start_planner(*planner_parameters)
    cell.start_dashboard(*dashboard)
    cell.watch()
    cell.wait_dashboard_sees(cell.watcher.feasible['revision'])


def open_page(driver, cell, path: str = '') -> None:
    driver.get(cell.url + path)
    wait_page_revision(driver, cell.watcher.feasible['revision'])


def wait_picture(driver, layout: str) -> None:
    wait_until(lambda: driver.execute_script(
        "return document.getElementById('picture').dataset.layout;") == layout,
        f'the {layout} picture')


def test_the_task_page_shows_the_planners_feasible_items_and_picture(cell):
    start(cell)
    with chromium() as driver:
        open_page(driver, cell)
        watcher = cell.watcher
        assert feasible_rows(driver) == expected_rows(watcher.feasible)
        assert text(driver, 'graph-name') == 'TableAssembly'
        assert text(driver, 'status') == 'running'
        assert '0 of 13 steps done' in text(driver, 'progress-text')
        assert 'remaining cost 4' in text(driver, 'progress-text')
        if graphviz_expected():
            wait_picture(driver, 'graphviz')
            assert 'laid out by Graphviz dot' in text(driver, 'picture-note')
            assert 'state-feasible' in svg_classes(driver, 'node:TableAssembly:Plate_initialPose')
        else:
            wait_picture(driver, 'structured')
            assert 'Graphviz is not installed' in text(driver, 'picture-note')

        # Perception confirms a state: the list, the progress and the picture follow.
        event = watcher.report('node', 'Plate_initialPose')
        wait_page_revision(driver, event['revision'])
        assert feasible_rows(driver) == expected_rows(watcher.feasible)
        assert ['hyperarc', 'TableAssembly', 'h0', 'cost 4'] in feasible_rows(driver)
        assert '1 of 13 steps done' in text(driver, 'progress-text')
        wait_until(lambda: 'Plate_initialPose' in text(driver, 'events'), 'the event log')
        if graphviz_expected():
            wait_until(lambda: 'state-solved' in svg_classes(
                driver, 'node:TableAssembly:Plate_initialPose'), 'the picture to follow')

        # A rejection is in the log with its reason.
        event = watcher.report('hyperarc', 'h3')
        assert not event['accepted']
        wait_until(lambda: event['reason'] in text(driver, 'events'), 'the rejection')

        # Everything the page loaded came from the dashboard itself.
        loaded = driver.execute_script(
            "return performance.getEntriesByType('resource').map(e => e.name);")
        assert loaded and all(name.startswith(cell.url) for name in loaded), loaded


def test_done_on_the_robots_console_moves_the_planner_and_the_page(cell):
    start(cell)
    watcher = cell.watcher
    for name in LEAVES:
        assert watcher.report('node', name)['accepted']
    watcher.wait_for(lambda: (watcher.assignments['assignments']['robot'] or {}).get('name')
                     == 'h0', 'h0 for the robot')
    with chromium(1024, 768) as driver:
        open_page(driver, cell, 'agent/robot')
        wait_until(lambda: text(driver, 'action-name') == 'h0', 'h0 on the console')
        assert text(driver, 'action-where') == 'TableAssembly'
        assert 'makes Plate_assemblyPose from Plate_initialPose' in text(driver,
                                                                         'action-detail')
        revision = watcher.feasible['revision']
        driver.find_element(BY_ID, 'done').click()
        watcher.wait_for(lambda: watcher.feasible['revision'] > revision
                         and any(e['action'] == 'hyperarc' for e in watcher.events),
                         'the planner to take the report')
        done = [e for e in watcher.events if e['action'] == 'hyperarc']
        assert [(e['name'], e['graph'], e['agent'], e['accepted']) for e in done] == [
            ('h0', 'TableAssembly', 'robot', True)]
        wait_until(lambda: text(driver, 'answer').startswith('✓ Accepted'), 'the answer')
        assert 'h0' in text(driver, 'answer')
        wait_page_revision(driver, watcher.feasible['revision'])
        wait_until(lambda: text(driver, 'action-name') == 'Nothing for you right now',
                   'the console to move on')

        # Perception confirms the plate's pose: the robot's next action is in a lower graph.
        event = watcher.report('node', 'Plate_assemblyPose')
        wait_page_revision(driver, event['revision'])
        wait_until(lambda: text(driver, 'action-name') == 'h2', 'h2 on the console')
        assert text(driver, 'action-where') == 'TableAssembly › ConnectLegPlate (for h1)'
        assert 'I did this' in text(driver, 'alternatives')     # h1, the robot's other way
        wait_until(lambda: driver.find_element(BY_ID, 'done').is_enabled(), 'Done enabled')
        driver.find_element(BY_ID, 'done').click()
        watcher.wait_for(lambda: any(e['action'] == 'hyperarc' and e['graph'] == LEG1
                                     for e in watcher.events), 'the second report')
        last = watcher.events[-1]
        assert (last['name'], last['graph'], last['agent'], last['accepted']) == (
            'h2', LEG1, 'robot', True)
        watcher.wait_for(lambda: watcher.feasible['revision'] >= last['revision'],
                         'the new state')
        # Its parent waits for perception now.
        assert [(i['kind'], i['graph'], i['name']) for i in watcher.feasible['feasible']] == [
            ('node', LEG1, 'Leg_Plate_Connected')]


def test_undo_on_the_console_shows_the_planners_answer(cell):
    start(cell)
    watcher = cell.watcher
    with chromium(1024, 768) as driver:
        open_page(driver, cell, 'agent/human')
        assert text(driver, 'action-name') == 'Nothing for you right now'
        driver.find_element(BY_ID, 'undo').click()
        wait_until(lambda: text(driver, 'answer').startswith('✗ Not accepted: nothing to undo'),
                   'the refusal')
        event = watcher.report('node', 'Plate_initialPose')
        wait_page_revision(driver, event['revision'])
        driver.find_element(BY_ID, 'undo').click()
        wait_until(lambda: text(driver, 'answer').startswith('✓ Accepted: undo'), 'the undo')
        watcher.wait_for(lambda: watcher.feasible['revision'] > event['revision'], 'undone')
        assert {'kind': 'node', 'graph': 'TableAssembly', 'name': 'Plate_initialPose',
                'cost': 4} in watcher.feasible['feasible']


def test_cant_do_it_reports_the_failure_to_the_planner(cell):
    start(cell)
    watcher = cell.watcher
    if not watcher.takes_failures():
        pytest.skip(f'{cell.planner_name} does not subscribe to failed_hyperarcs (the '
                    'failures issue has not landed): "Can\'t do it" cannot be tried')
    for name in LEAVES:
        assert watcher.report('node', name)['accepted']
    with chromium(1024, 768) as driver:
        open_page(driver, cell, 'agent/robot')
        wait_until(lambda: text(driver, 'action-name') == 'h0', 'h0 on the console')
        wait_until(lambda: driver.find_element(BY_ID, 'cant').is_enabled(), 'the button')
        driver.find_element(BY_ID, 'cant').click()
        driver.find_element(BY_ID, 'cant-reason').send_keys('the gripper is open')
        driver.find_element(BY_ID, 'cant-send').click()
        watcher.wait_for(lambda: any(e.get('action') == 'failed' for e in watcher.events),
                         'the failure event')
        failed = next(e for e in watcher.events if e.get('action') == 'failed')
        assert (failed['name'], failed['graph'], failed['agent']) == (
            'h0', 'TableAssembly', 'robot')
        wait_until(lambda: text(driver, 'answer').startswith(
            '✓ Accepted' if failed['accepted'] else '✗'), 'the answer on the page')


def test_a_dead_end_is_shown_with_its_reason(cell, tmp_path):
    graph = tmp_path / 'Shared.txt'
    graph.write_text('Shared 4 r\nr 0\na 0\nb 0\nc 0\nh1 2 r 1 -\na\nb\nh2 1 a 1 -\nc\n'
                     'h3 1 b 1 -\nc\n')
    start(cell, f'graph_file:={graph}')
    watcher = cell.watcher
    assert watcher.report('node', 'c')['accepted']
    with chromium() as driver:
        open_page(driver, cell)
        event = watcher.report('hyperarc', 'h2')
        assert event['accepted']
        watcher.wait_for(lambda: watcher.feasible['dead_end'], 'the dead end')
        wait_page_revision(driver, watcher.feasible['revision'])
        assert text(driver, 'status') == 'DEAD END'
        # The reason in the planner's words is behind the details (test_dashboard_stuck).
        assert watcher.feasible['stuck']['headline'] in text(driver, 'banner')
        open_stuck_details(driver)
        assert watcher.feasible['dead_end_reason'] in text(driver, 'banner')


def test_the_structured_view_without_graphviz(cell, artefacts):
    start(cell, dashboard=('layout:=structured',))
    watcher = cell.watcher
    with chromium() as driver:
        open_page(driver, cell)
        wait_picture(driver, 'structured')
        assert 'structured view' in text(driver, 'picture-note')
        sections = driver.execute_script(
            "return [...document.querySelectorAll('#picture details.instance')].map(d => "
            "[d.dataset.scope, d.open, d.parentElement.closest('details') ? "
            "d.parentElement.closest('details').dataset.scope : null]);")
        # Lower instances are nested in the section of the graph that refines into them.
        assert sections == [['TableAssembly', True, None],
                            [LEG1, False, 'TableAssembly'],
                            ['TableAssembly:h2:ConnectLegPlate', False, 'TableAssembly']]

        def badge(key: str) -> str:
            return driver.execute_script(
                'const row = document.querySelector(`#picture li[data-key="${arguments[0]}"]`);'
                "return row ? row.querySelector('.badge').textContent : null;", key)

        assert badge('node:TableAssembly:Plate_initialPose') == 'feasible'
        assert badge('hyperarc:TableAssembly:h0') == 'not yet'
        watcher.report('node', 'Plate_initialPose')
        wait_until(lambda: badge('node:TableAssembly:Plate_initialPose') == 'solved',
                   'the structured view to follow the planner')
        assert badge('hyperarc:TableAssembly:h0') == 'feasible'
        save_screenshot(driver, 'dashboard_structured.png', artefacts)


def test_latency_from_the_planners_publication_to_the_page(cell, artefacts):
    """Plays the shipped example to the end twice (a reset between) with the page open, and
    prints how long each new ~/feasible took to reach the page."""
    start(cell)
    watcher = cell.watcher
    with chromium() as driver:
        open_page(driver, cell)
        samples, painted = [], []
        for run in range(2):
            while not watcher.feasible['solved']:
                revision = watcher.play_cheapest()['revision']
                wait_page_revision(driver, revision)
                entry = driver.execute_script(
                    'return window.andorDashboard.applied.find(e => e.revision === '
                    'arguments[0]) || null;', revision)
                if entry is None:   # a later revision overtook it; nothing to measure
                    continue
                wait_until(lambda: driver.execute_script(
                    'return window.andorDashboard.applied.find(e => e.revision === '
                    'arguments[0]).painted;', revision), 'the paint')
                entry = driver.execute_script(
                    'return window.andorDashboard.applied.find(e => e.revision === '
                    'arguments[0]);', revision)
                published = watcher.published_at[revision]
                samples.append(entry['at'] / 1000 - published)
                painted.append(entry['painted'] / 1000 - published)
            assert text(driver, 'status') == 'SOLVED'
            if run == 0:
                status, answer = post_json(cell.url + 'api/reset', {})
                assert status == 200, answer
                watcher.wait_for(lambda: not watcher.feasible['solved'], 'the reset')
                wait_page_revision(driver, watcher.feasible['revision'])
    assert len(samples) >= 20, samples

    def figures(values: list[float]) -> str:
        ms = sorted(v * 1000 for v in values)
        return (f'median {statistics.median(ms):.1f} ms, p90 {ms[int(0.9 * (len(ms) - 1))]:.1f}'
                f' ms, max {ms[-1]:.1f} ms')

    report = (f'dashboard latency, planner publication of ~/feasible (DDS source timestamp) '
              f'to the page: {len(samples)} updates; DOM updated: {figures(samples)}; '
              f'painted: {figures(painted)}; each (ms): '
              + ' '.join(f'{v * 1000:.0f}' for v in samples))
    print('\n' + report)
    os.makedirs(artefacts, exist_ok=True)
    with open(os.path.join(artefacts, 'latency.txt'), 'w', encoding='utf-8') as stream:
        stream.write(report + '\n')


def play(watcher, steps: int) -> None:
    for _ in range(steps):
        watcher.play_cheapest()


def test_screenshots_of_the_shipped_example(cell, artefacts):
    start(cell)
    watcher = cell.watcher
    play(watcher, 5)     # the plate is in place; leg 1's lower graph is active
    assert not watcher.report('hyperarc', 'h3')['accepted']   # a rejection in the log
    revision = watcher.feasible['revision']
    with chromium() as driver:
        open_page(driver, cell)
        if graphviz_expected():
            wait_picture(driver, 'graphviz')
        wait_until(lambda: 'not feasible yet' in text(driver, 'events'), 'the event log')
        save_screenshot(driver, 'dashboard_task.png', artefacts)
        for agent in ('human', 'robot'):
            open_page(driver, cell, f'agent/{agent}')
            assert page_revision(driver) == revision
            save_screenshot(driver, f'dashboard_{agent}.png', artefacts)
        assert text(driver, 'action-name') == 'h2'


def test_screenshot_of_a_20_leg_hierarchical_table(cell, artefacts, tmp_path):
    top = write_table(str(tmp_path / 'table20'), 20, hierarchical=True)
    start(cell, f'graph_file:={top}')
    watcher = cell.watcher
    play(watcher, 29)     # the leaves, the plate, legs 1 and 2: the robot is at leg 3
    with chromium() as driver:
        open_page(driver, cell)
        if graphviz_expected():
            wait_picture(driver, 'graphviz')
            # 21 graph instances: the picture leaves out the inactive lower ones.
            drawn = driver.execute_script(
                "return [...document.querySelectorAll('#picture g.andor-instance')].map("
                "g => g.id + ' ' + g.getAttribute('class'));")
            assert 'graph:TableAssembly node andor-instance active' in [
                d.replace('cluster', 'node') for d in drawn]
            assert all(d.endswith(' active') for d in drawn), drawn
            folded = int(re.search(r'(\d+) inactive lower graphs? left out',
                                   text(driver, 'picture-note')).group(1))
            assert len(drawn) + folded == 21
        else:
            wait_picture(driver, 'structured')
        assert feasible_rows(driver) == expected_rows(watcher.feasible)
        save_screenshot(driver, 'dashboard_table20.png', artefacts)
        if graphviz_expected():
            # Too big to read whole: the page opens at full size on the robot's next action.
            robot = watcher.assignments['assignments']['robot']
            assert robot is not None
            assert driver.execute_script(
                "const pane = document.getElementById('picture').getBoundingClientRect();"
                'const box = document.getElementById(arguments[0]).getBoundingClientRect();'
                'return box.left >= pane.left && box.right <= pane.right && '
                'box.top >= pane.top && box.bottom <= pane.bottom;',
                f'hyperarc:{robot["graph"]}:{robot["name"]}')
            driver.find_element(BY_ID, 'zoom-fit').click()
            save_screenshot(driver, 'dashboard_table20_overview.png', artefacts)


#: Names a graph file may hold that would be markup, or a DOT attribute, if not escaped.
CRAFTED_NODES = ('<img/src=x/onerror=window.owned=1>', '<b>bold</b>')
CRAFTED_ARC = 'x"];z[URL="javascript_alert(3)"'


@pytest.mark.parametrize('layout', ['graphviz', 'structured'])
def test_a_crafted_name_is_drawn_as_text(cell, tmp_path, artefacts, layout):
    graph = tmp_path / 'Odd.txt'
    graph.write_text(f'Odd 3 r"oot\nr"oot 0\n{CRAFTED_NODES[0]} 1\n{CRAFTED_NODES[1]} 1\n'
                     f'{CRAFTED_ARC} 2 r"oot 1 -\n{CRAFTED_NODES[0]}\n{CRAFTED_NODES[1]}\n')
    if layout == 'graphviz' and not graphviz_expected():
        pytest.skip('Graphviz is not installed')
    start(cell, f'graph_file:={graph}', dashboard=(f'layout:={layout}',))
    with chromium() as driver:
        open_page(driver, cell)
        wait_picture(driver, layout)
        # Nothing from a name became an element, a link or a script in the picture.
        made = driver.execute_script(
            "const p = document.getElementById('picture');"
            "return [p.querySelectorAll('img, b, script, a, [href], [onerror]').length, "
            'window.owned === undefined];')
        assert made == [0, True]
        if layout == 'graphviz':
            for name in (*CRAFTED_NODES, 'r"oot'):
                assert driver.execute_script(
                    'const g = document.getElementById(arguments[0]);'
                    "return g ? g.querySelector('text').textContent : null;",
                    f'node:Odd:{name}') == name
            assert driver.execute_script(
                'return document.getElementById(arguments[0]).querySelector("text")'
                '.textContent;', f'hyperarc:Odd:{CRAFTED_ARC}') == CRAFTED_ARC
        else:
            names = driver.execute_script(
                "return [...document.querySelectorAll('#picture li[data-key] .name')]"
                '.map(e => e.textContent);')
            assert set(names) == {'r"oot (root)', *CRAFTED_NODES, CRAFTED_ARC}, names
        save_screenshot(driver, f'dashboard_crafted_{layout}.png', artefacts)
