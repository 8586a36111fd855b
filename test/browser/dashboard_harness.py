"""The harness of the dashboard tests: a planner and a dashboard as the user runs them (two
processes, discovery on this machine, a ROS domain and namespace of their own), a watcher
node in this process that sees what the planner publishes (with DDS source timestamps), and
headless Chromium driven by Selenium.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from typing import Callable, Iterator, Optional
import urllib.error
import urllib.request

import pytest
from rclpy.node import Node

# The subprocess helpers of the ROS tests (environment, entry points, domains).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                'ros'))
from ros_harness import (answer_of, entry_point, LocalhostRos, ros_environment,  # noqa: E402
                         subprocess_domain, unique_namespace, wait_on)

from andor_planner.client import PlannerClient  # noqa: E402

#: Generous: two processes discover each other and a browser starts on a loaded 2-core box.
TIMEOUT = 30.0
CHROMIUM = '/usr/bin/chromium'
CHROMEDRIVER = '/usr/bin/chromedriver'
_URL = re.compile(r'dashboard of \S+ on (http://\S+?/)')


def missing(what: str) -> None:
    """Skip loudly where a system package is missing, fail in CI (.ci/run installs it)."""
    message = (f'{what} is not installed: apt-get install chromium chromium-driver graphviz '
               '(.ci/run does)')
    if os.environ.get('CI'):
        pytest.fail(message)
    sys.stderr.write(f'\n*** SKIPPED BROWSER TEST: {message} ***\n')
    pytest.skip(message)


def wait_until(condition: Callable[[], object], what: str, timeout: float = TIMEOUT,
               poll: float = 0.02):
    """Poll until condition() is truthy and return it; fail the test after `timeout` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(poll)


class Watcher(Node):
    """Sees what the planner publishes (each ~/feasible with its source timestamp), and sends
    reports the way perception or an executor would: an `andor_planner.client.PlannerClient`
    on this node, with waits for the tests."""

    def __init__(self, planner: str, **kwargs):
        super().__init__('dashboard_test_watcher', **kwargs)
        self.planner = planner
        self.changed = threading.Condition()
        self.feasible: Optional[dict] = None
        self.assignments: Optional[dict] = None
        self.events: list[dict] = []
        #: revision -> wall-clock time (s) the planner published that ~/feasible.
        self.published_at: dict[int, float] = {}
        self.client = PlannerClient(self, planner)
        self.client.on_feasible = self._on_feasible
        self.client.on_assignments = lambda doc: self._notify(
            lambda: setattr(self, 'assignments', doc))
        self.client.on_event = lambda event: self._notify(lambda: self.events.append(event))

    def _notify(self, change: Callable[[], None]) -> None:
        with self.changed:
            change()
            self.changed.notify_all()

    def _on_feasible(self, doc: dict) -> None:
        def change() -> None:
            self.feasible = doc
            self.published_at[doc['revision']] = self.client.feasible_stamp
        self._notify(change)

    def wait_for(self, condition: Callable[[], bool], what: str,
                 timeout: float = TIMEOUT) -> None:
        wait_on(self.changed, condition, what, timeout, lambda: f'last feasible: {self.feasible}')

    def wait_connected(self) -> None:
        self.wait_for(lambda: self.feasible is not None and self.assignments is not None
                      and all(self.client.matched(kind) for kind in ('node', 'hyperarc')),
                      'the planner')

    def takes_failures(self) -> bool:
        """Whether the planner subscribes to failure reports (the failures issue)."""
        return self.client.takes('failed')

    def report(self, kind: str, name: str, graph: Optional[str] = None,
               agent: Optional[str] = None) -> dict:
        """Send one report and return the planner's answer to it (matched by the client: a
        late event of an undo or reset through the dashboard, say, may come in between)."""
        item = {'name': name, **({'graph': graph} if graph else {}),
                **({'agent': agent} if agent else {})}
        return answer_of(self.client.report(kind, item), lambda: f'last feasible: '
                         f'{self.feasible}', TIMEOUT)

    def play_cheapest(self) -> dict:
        """One step of the golden traces' policy: the cheapest offered item, nodes first on
        ties; returns its (accepted) event."""
        offered = self.feasible['feasible']
        item = min(offered, key=lambda i: (i['cost'] is None, i['cost'] or 0,
                                           i['kind'] != 'node'))
        event = self.report(item['kind'], item['name'], item['graph'], item.get('agent'))
        assert event['accepted'], event
        revision = event['revision']
        self.wait_for(lambda: self.feasible['revision'] >= revision, f'revision {revision}')
        return event


class Cell:
    """A planner and a dashboard in processes of their own, and a watcher in this one."""

    def __init__(self, tmp_path):
        self.tmp_path = tmp_path
        self.domain = subprocess_domain()
        self.namespace = unique_namespace('dash')
        self.planner_name = f'{self.namespace}/andor_planner'
        self.env = ros_environment(tmp_path, self.domain, run_source=True)
        self.processes: list[tuple[subprocess.Popen, object]] = []
        self._logs: dict[int, str] = {}
        self.watcher: Optional[Watcher] = None
        self._ros: Optional[LocalhostRos] = None
        self.url = ''

    def start_process(self, name: str, command: list[str]) -> subprocess.Popen:
        log = open(self.tmp_path / f'{name}.log', 'w+', encoding='utf-8')
        process = subprocess.Popen(command, env=self.env, stdout=log, stderr=log,
                                   start_new_session=True)
        self.processes.append((process, log))
        self._logs[process.pid] = log.name
        return process

    def log(self, process: subprocess.Popen) -> str:
        """What the process wrote so far (stdout and stderr)."""
        with open(self._logs[process.pid], encoding='utf-8') as stream:
            return stream.read()

    def start_planner(self, *parameters: str) -> subprocess.Popen:
        args = ['--ros-args', '-r', f'__ns:={self.namespace}']
        for parameter in parameters:
            args += ['-p', parameter]
        self.planner = self.start_process('planner', entry_point('planner_node') + args)
        return self.planner

    def start_dashboard(self, *parameters: str, command: Optional[list[str]] = None,
                        name: str = 'dashboard') -> str:
        """Start a dashboard on a free port for this cell's planner; return its URL."""
        args = ['--ros-args', '-r', f'__ns:={self.namespace}', '-p', 'port:=0',
                '-p', f'planner:={self.planner_name}']
        for parameter in parameters:
            args += ['-p', parameter]
        process = self.start_process(name, (command or entry_point('dashboard')) + args)

        def served() -> Optional[str]:
            if process.poll() is not None:
                raise AssertionError(f'the dashboard exited with {process.returncode}:\n'
                                     + self.log(process))
            found = _URL.search(self.log(process))
            return found.group(1) if found else None

        self.url = wait_until(served, 'the dashboard to serve', timeout=TIMEOUT * 2)
        self.dashboard = process
        return self.url

    def watch(self) -> Watcher:
        """The watcher node, in a context of its own on this cell's domain."""
        self._ros = LocalhostRos(self.domain)
        self.watcher = self._ros.add(Watcher(self.planner_name, context=self._ros.context))
        self.watcher.wait_connected()
        return self.watcher

    def state(self) -> dict:
        return get_json(self.url + 'api/state')

    def wait_dashboard_sees(self, revision: int) -> dict:
        """Wait until the dashboard's /api/state shows at least `revision` and it hears the
        planner's events; return that state."""
        def seen() -> Optional[dict]:
            state = self.state()
            feasible = state['feasible']
            return state if (state['connected'] and state['events_connected'] and feasible
                             and feasible['revision'] >= revision) else None

        return wait_until(seen, f'the dashboard to show revision {revision}')

    def started(self, *dashboard_parameters: str) -> 'Cell':
        """A planner, a dashboard following it (with these parameters) and the watcher,
        once the dashboard shows the planner's current revision."""
        self.start_planner()
        self.start_dashboard(*dashboard_parameters)
        self.watch()
        self.wait_dashboard_sees(self.watcher.feasible['revision'])
        return self

    def close(self) -> None:
        if self._ros is not None:
            self._ros.close()
        for process, log in self.processes:
            if process.poll() is None:
                process.terminate()
                try:
                    process.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=20)
            log.close()


def get_json(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=TIMEOUT) as response:
        return json.loads(response.read())


def post_json(url: str, body, headers: Optional[dict] = None,
              content_type: str = 'application/json') -> tuple[int, dict]:
    """POST a body (JSON-encoded unless bytes); return (HTTP status, JSON answer)."""
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, method='POST', headers={
        'Content-Type': content_type, **(headers or {})})
    try:
        with urllib.request.urlopen(request, timeout=TIMEOUT) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


@contextlib.contextmanager
def chromium(width: int = 1440, height: int = 1000) -> Iterator[object]:
    """Headless Chromium through Selenium (Debian's chromium and chromium-driver)."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        missing('selenium (the Python package)')
    for path, what in ((CHROMIUM, 'chromium'), (CHROMEDRIVER, 'chromium-driver')):
        if not os.access(path, os.X_OK):
            missing(what)
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in ('--headless=new', '--no-sandbox', '--disable-dev-shm-usage',
                     f'--window-size={width},{height}', '--hide-scrollbars'):
        options.add_argument(argument)
    # The console's messages (CSP violations among them) for driver.get_log('browser').
    options.set_capability('goog:loggingPrefs', {'browser': 'ALL'})
    # Explicit driver path: Selenium Manager would try to download one.
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(TIMEOUT)
    try:
        yield driver
    finally:
        driver.quit()


def open_stuck_details(driver, timeout: float = TIMEOUT) -> None:
    """Click the stuck banner's "details" open, as a person would. The banner is drawn again
    when a late document arrives (the plan, the picture): a summary found just before that
    is gone when clicked, so it is found again until the details are open."""
    from selenium.common.exceptions import StaleElementReferenceException

    def opened() -> bool:
        try:
            driver.find_element('css selector', '#stuck-details summary').click()
        except StaleElementReferenceException:
            return False
        return bool(driver.execute_script(
            "const d = document.getElementById('stuck-details'); return d && d.open;"))
    wait_until(opened, 'the stuck banner\'s details open', timeout)


def page_revision(driver) -> Optional[int]:
    value = driver.execute_script('return document.body.dataset.revision || null;')
    return None if value is None else int(value)


def wait_page_revision(driver, revision: int, timeout: float = TIMEOUT) -> None:
    wait_until(lambda: (page_revision(driver) or -1) >= revision,
               f'the page to show revision {revision}', timeout)


ARTEFACTS_ENV = 'ANDOR_TEST_ARTEFACTS'
DOC_IMAGES_ENV = 'ANDOR_UPDATE_DOC_IMAGES'
DOC_IMAGES = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), 'docs', 'images')


def save_screenshot(driver, name: str, artefacts: str) -> str:
    """A screenshot into the artefacts folder; also into docs/images/ when
    ANDOR_UPDATE_DOC_IMAGES=1 (never in CI, which must not change the checkout)."""
    os.makedirs(artefacts, exist_ok=True)
    path = os.path.join(artefacts, name)
    assert driver.save_screenshot(path), path
    if os.environ.get(DOC_IMAGES_ENV) == '1' and not os.environ.get('CI'):
        os.makedirs(DOC_IMAGES, exist_ok=True)
        shutil.copyfile(path, os.path.join(DOC_IMAGES, name))
    return path
