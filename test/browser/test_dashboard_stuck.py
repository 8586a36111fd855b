"""A stuck task in a real browser: the dead end and the wait for an agent who is away.

The shipped table assembly is played to the first leg's connection, where the robot fails
h3: the human's h4_human is the way left. The human marked away (on a call) makes the
task wait for the human; the human failing h4_human makes it a dead end. The pages show
either in a look of its own (no full green bar; amber for waiting, red for a dead end), the
headline in one sentence, the whole chain behind a "details" disclosure, the remedies as
text, and never widen a phone's page. Screenshots at tablet and phone sizes go to the
artefacts (and to docs/images/ with ANDOR_UPDATE_DOC_IMAGES=1).
"""
from __future__ import annotations

import contextlib
from typing import Iterator

import pytest

from dashboard_harness import (chromium, open_stuck_details, save_screenshot,
                               wait_page_revision, wait_until)
from ros_harness import answer_of

LEG1 = 'TableAssembly:h1:ConnectLegPlate'
BY_ID = 'id'
TO_THE_LEG = [('node', 'Plate_initialPose', None), ('node', 'Leg1_initialPose', None),
              ('hyperarc', 'h0', None), ('node', 'Plate_assemblyPose', None),
              ('hyperarc', 'h1', LEG1), ('node', 'Leg_middlePose', LEG1)]
TABLET, PHONE = (1024, 768), (390, 844)


@contextlib.contextmanager
def browser(width: int, height: int) -> Iterator[object]:
    """Chromium with a viewport of exactly width x height: a headless window is at least
    500 px wide, so a phone's width is emulated (as the browser's device mode does)."""
    with chromium(max(width, 500), height) as driver:
        driver.execute_cdp_cmd('Emulation.setDeviceMetricsOverride', {
            'width': width, 'height': height, 'deviceScaleFactor': 1,
            'mobile': width < 500})
        yield driver


def start_at_the_leg(cell) -> None:
    """Planner and dashboard up, the task played to the first leg, the robot's h3 failed."""
    cell.start_planner()
    cell.start_dashboard()
    watcher = cell.watch()
    if not watcher.takes_failures():
        pytest.skip(f'{cell.planner_name} does not take failure reports')
    for kind, name, graph in TO_THE_LEG:
        assert watcher.report(kind, name, graph)['accepted'], name
    assert watcher.report('failed', 'h3', LEG1, 'robot')['accepted']
    watcher.wait_for(lambda: watcher.feasible['blocked'], 'h3 blocked')
    assert not watcher.feasible['dead_end']


def set_away(cell, agent: str, available: bool, reason: str = '') -> None:
    watcher = cell.watcher
    event = answer_of(watcher.client.report('availability', {
        'agent': agent, 'available': available, 'reason': reason}),
        lambda: f'last feasible: {watcher.feasible}')
    assert event['accepted'], event
    watcher.wait_for(lambda: watcher.feasible['revision'] >= event['revision'],
                     f'revision {event["revision"]}')


def shown(cell, driver, path: str = '') -> dict:
    """Open the page at the planner's latest state; return that ~/feasible."""
    feasible = cell.watcher.feasible
    cell.wait_dashboard_sees(feasible['revision'])
    driver.get(cell.url + path)
    wait_page_revision(driver, feasible['revision'])
    return feasible


def page(driver) -> dict:
    """What a person sees of the stuck state, and the page's width."""
    return driver.execute_script("""
        const $ = (id) => document.getElementById(id);
        const details = $('stuck-details');
        const bar = $('progress-bar');
        return {
          chip: $('status').textContent, chipClass: $('status').className,
          banner: $('banner').className, title: $('stuck-title') && $('stuck-title').innerText,
          headline: $('stuck-headline') && $('stuck-headline').innerText,
          remedies: [...document.querySelectorAll('#stuck-remedies li')].map(
            (li) => [li.dataset.action, li.textContent]),
          detailsOpen: details ? details.open : null,
          chainShown: details ? details.querySelector('ol').checkVisibility() : null,
          chain: details ? [...details.querySelectorAll('li')].map((li) => li.textContent) : [],
          barWidth: bar.getBoundingClientRect().width,
          barColour: getComputedStyle(bar).backgroundImage,
          track: bar.parentElement.className,
          progress: $('progress-text').textContent,
          scrollWidth: document.documentElement.scrollWidth,
          bannerColour: getComputedStyle($('banner')).backgroundColor,
          viewport: window.innerWidth,
        };""")


def assert_stuck_look(seen: dict, feasible: dict) -> None:
    stuck = feasible['stuck']
    assert feasible['progress']['fraction'] is None
    assert seen['barWidth'] == 0, seen           # no fill at all, so no full green bar
    assert seen['headline'] == stuck['headline']
    # The chain is behind the disclosure, closed at first.
    assert seen['detailsOpen'] is False and seen['chainShown'] is False
    assert seen['chain'] == stuck['chain']
    assert [action for action, _ in seen['remedies']] == [r['action'] for r in stuck['remedies']]
    assert 'the whole chain' not in seen['headline']
    assert f'{feasible["progress"]["done"]} steps done' in seen['progress']
    assert ' of ' not in seen['progress'].split('·')[0]


def test_a_dead_end_shows_no_full_bar_a_headline_and_the_chain_behind_details(cell, artefacts):
    start_at_the_leg(cell)
    assert cell.watcher.report('failed', 'h4_human', LEG1, 'human')['accepted']
    cell.watcher.wait_for(lambda: cell.watcher.feasible['dead_end'], 'the dead end')
    with browser(*TABLET) as driver:
        feasible = shown(cell, driver)
        assert feasible['stuck']['kind'] == 'dead_end'
        seen = page(driver)
        assert seen['chip'] == 'DEAD END' and seen['banner'] == 'banner stuck dead'
        assert seen['title'] == 'Dead end: the task cannot be finished as things stand.'
        assert_stuck_look(seen, feasible)
        assert seen['track'] == 'progress dead'
        assert seen['remedies'][0][1].startswith('undo the last failure (h4_human')
        assert 'reset the task' in seen['remedies'][-1][1]
        # The raw reason (scopes, nested brackets) is not what the page shows.
        assert 'TableAssembly:h1:ConnectLegPlate' not in driver.find_element(
            BY_ID, 'banner').text
        save_screenshot(driver, 'dashboard_dead_end.png', artefacts)
        open_stuck_details(driver)
        wait_until(lambda: page(driver)['chainShown'], 'the chain, opened')
        text = driver.find_element(BY_ID, 'banner').text
        assert all(line in text for line in feasible['stuck']['chain'])
        save_screenshot(driver, 'dashboard_dead_end_details.png', artefacts)
        # The robot's console says so too.
        shown(cell, driver, 'agent/robot')
        seen = page(driver)
        assert seen['chip'] == 'DEAD END' and seen['barWidth'] == 0
        assert driver.find_element(BY_ID, 'action-name').text == 'The task is at a dead end'
    with browser(*PHONE) as driver:
        shown(cell, driver)
        assert page(driver)['viewport'] == PHONE[0]
        assert page(driver)['scrollWidth'] <= PHONE[0]
        open_stuck_details(driver)
        wait_until(lambda: page(driver)['chainShown'], 'the chain, opened')
        assert page(driver)['scrollWidth'] <= PHONE[0]
        save_screenshot(driver, 'dashboard_dead_end_phone.png', artefacts)
        shown(cell, driver, 'agent/human')
        assert page(driver)['scrollWidth'] <= PHONE[0]


def test_the_human_away_is_shown_as_waiting_for_the_human_not_a_red_dead_end(cell, artefacts):
    start_at_the_leg(cell)
    set_away(cell, 'human', False, 'on a call')
    with browser(*TABLET) as driver:
        feasible = shown(cell, driver)
        assert feasible['dead_end'] and feasible['stuck']['kind'] == 'waiting_for_agent'
        seen = page(driver)
        assert seen['chip'] == 'WAITING' and seen['banner'] == 'banner stuck waiting'
        assert seen['title'] == 'Waiting for the human: away, on a call.'
        assert 'waiting for the human: away, on a call' in seen['progress']
        assert_stuck_look(seen, feasible)
        assert seen['track'] == 'progress waiting'
        assert seen['remedies'][0] == ['agent_back', 'the human comes back']
        dead_red = 'rgb(253, 236, 234)'        # .banner's red (dashboard.css #fdecea)
        assert seen['bannerColour'] != dead_red
        save_screenshot(driver, 'dashboard_waiting.png', artefacts)
        shown(cell, driver, 'agent/human')
        assert driver.find_element(BY_ID, 'action-name').text == 'The task is waiting for you'
        assert page(driver)['chip'] == 'WAITING'
        shown(cell, driver, 'agent/robot')
        assert driver.find_element(BY_ID, 'action-name').text == 'Waiting for the human'
    with browser(*PHONE) as driver:
        shown(cell, driver)
        assert page(driver)['scrollWidth'] <= PHONE[0]
        save_screenshot(driver, 'dashboard_waiting_phone.png', artefacts)
        # The human comes back: the task goes on, the bar fills again.
        set_away(cell, 'human', True)
        feasible = shown(cell, driver)
        assert not feasible['dead_end'] and feasible['stuck'] is None
        seen = page(driver)
        assert seen['chip'] == 'running' and seen['track'] == 'progress'
        assert seen['barWidth'] > 0
        assert page(driver)['scrollWidth'] <= PHONE[0]
