"""The dashboard: a web page that shows a running planner and lets the people in the cell
report what they did (``ros2 run andor_planner dashboard``).

An rclpy node (named ``dashboard``) follows one planner node's latched documents and its
events, and an aiohttp server in a thread of its own (andor_planner/web/server.py) serves
the pages: ``/`` the live task, ``/agent/<name>`` a console for one agent (Done, Can't do it,
Undo). What a page sends goes to the planner on its own topics and services, and the page
shows the planner's answer.

    dashboard --ros-args -p port:=8080 -p planner:=/andor_planner

The token that requests which change state need is never a parameter (any DDS peer can
read parameters) and never logged: it comes from a file only its owner can read
(``-p token_file:=PATH``, mode 0600) or from the environment (``ANDOR_DASHBOARD_TOKEN``);
one made up for an address that is not loopback is shown once on the terminal (stderr).
"""
from __future__ import annotations

from collections import deque
from concurrent.futures import Future, InvalidStateError
import json
import os
import stat
import sys
import threading
import time
from typing import Any, Optional

from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
import rclpy
from rclpy.exceptions import NameValidationException, ParameterException
import rclpy.logging
from rclpy.node import Node

from ..client import PlannerClient
from ..web.picture import FOLDS, LAYOUTS
from ..web.sizes import summarise_event
from .interface import (DEFAULT_PLANNER, FAILED_HYPERARCS, GET_PLAN, GRAPH_STATE,
                        SOLVED_HYPERARCS, SOLVED_NODES)
from .planner_node import ignore_late_interrupts, spin_until_shutdown

NODE_NAME = 'dashboard'
#: Events kept for the pages' logs (the newest).
EVENTS_KEPT = 200
#: How often the node looks whether the planner is there and what it subscribes to.
WATCH_PERIOD = 0.5
#: The topic each report kind goes on; the planner names it as the event's source.
REPORT_TOPIC = {'node': SOLVED_NODES, 'hyperarc': SOLVED_HYPERARCS, 'failed': FAILED_HYPERARCS}
#: The environment variable a token may come in (when no token_file is given).
TOKEN_ENV = 'ANDOR_DASHBOARD_TOKEN'


def _descriptor(description: str, integer_range: Optional[tuple[int, int]] = None,
                dynamic: bool = False) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=True,
                                     dynamic_typing=dynamic)
    if integer_range is not None:
        descriptor.integer_range = [IntegerRange(from_value=integer_range[0],
                                                 to_value=integer_range[1], step=1)]
    return descriptor


#: name -> (default, descriptor); all read-only (restart the dashboard to change them).
PARAMETERS: dict[str, tuple[Any, ParameterDescriptor]] = {
    'planner': (DEFAULT_PLANNER, _descriptor(
        'The planner node to show: its full name (its topics are under it), or a name '
        'relative to the dashboard\'s namespace.')),
    'host': ('127.0.0.1', _descriptor(
        'Address the web server binds to. Loopback by default; any other address needs the '
        'token for every request that changes state.')),
    # An empty default: rclpy cannot type an empty list (it would take it for bytes), and a
    # parameter declared by type alone stays unset, which breaks GetParameters for every
    # parameter of the node; so the type is checked in _configure.
    'allowed_hosts': ([], _descriptor(
        'More names the dashboard may be reached by (the Host header: name or name:port), '
        'beside loopback and, bound to another address, this machine\'s own names and '
        'addresses; e.g. a reverse proxy\'s name. Any other Host is refused (DNS '
        'rebinding).', dynamic=True)),
    'port': (8080, _descriptor('TCP port of the web server; 0: any free port (logged).',
                               (0, 65535))),
    'token_file': ('', _descriptor(
        'A file holding the token for requests that change state (Authorization: Bearer '
        '<token>; pages take it as ?token=); it must be readable by its owner only (chmod '
        '600). Empty: $ANDOR_DASHBOARD_TOKEN, else none on loopback and a random one (shown '
        'once on the terminal) on any other address.')),
    'layout': ('auto', _descriptor(
        'The picture: auto (Graphviz when installed, else a structured view), graphviz, or '
        'structured.')),
    'fold_inactive': ('auto', _descriptor(
        'Leave the inactive lower graphs out of the Graphviz picture: auto (in hierarchies of '
        'more than 12 graph instances), always, never. The structured view shows them all.')),
    'max_picture_items': (3000, _descriptor(
        'Above this many nodes and hyper-arcs the page shows the structured view instead of '
        'a Graphviz picture (layouts of huge graphs take minutes).', (1, 10_000_000))),
}


class DashboardConfigError(Exception):
    """A parameter value the dashboard cannot run with."""


def _settle(future: Future, value: Any) -> None:
    """Give a future its result unless whoever waited for it gave up."""
    if not future.done():
        try:
            future.set_result(value)
        except InvalidStateError:   # cancelled meanwhile by a timed-out request
            pass


class DashboardNode(Node):
    """Follows one planner node for the dashboard's pages, and reports for them.

    Parameters (read-only, see `PARAMETERS`): planner, host, port, allowed_hosts,
    token_file, layout, fold_inactive, max_picture_items. A `token` parameter is refused
    (`refuse_token_parameter`).

    Talks to the planner through one `andor_planner.client.PlannerClient`: follows its
    ~/feasible, ~/assignments and ~/events, and ~/graph and ~/graph_state for the picture
    (the task's structure and each item's state); reports on its report topics (each page's
    report gets the planner's answer to it); calls <planner>/get_plan (after every new
    revision), <planner>/undo, <planner>/reset.

    It is the server's `PlannerLink`: `snapshot`, `report` and `trigger` may be called from
    the web server's thread.
    """

    def __init__(self, **kwargs):
        """Declare the parameters and follow the planner they name. Raises
        DashboardConfigError (leaving nothing behind) on a value it cannot use."""
        super().__init__(NODE_NAME, **kwargs)
        self._lock = threading.Lock()
        self._feasible: Optional[dict] = None
        self._assignments: Optional[dict] = None
        self._plan: Optional[dict] = None
        self._graph: Optional[dict] = None
        self._graph_state: Optional[dict] = None
        self._events: deque[dict] = deque(maxlen=EVENTS_KEPT)
        self._connected = False
        self._events_connected = False
        self._failures_supported = False
        self._plan_in_flight = False
        self._server = None
        try:
            self.planner = self._configure()
            self._create_endpoints()
        except BaseException:
            self.destroy_node()
            raise

    def _configure(self) -> str:
        """Declare and check the parameters; return the planner's full name."""
        refuse_token_parameter(self)
        try:
            for name, (default, descriptor) in PARAMETERS.items():
                self.declare_parameter(name, default, descriptor)
        except ParameterException as err:   # a wrong type or a value out of range
            raise DashboardConfigError(str(err)) from None
        hosts = self._param('allowed_hosts')
        if isinstance(hosts, str):
            hosts = [hosts]
        if not isinstance(hosts, (list, tuple)) or not all(isinstance(h, str) for h in hosts):
            raise DashboardConfigError('allowed_hosts must be a list of host names, e.g. '
                                       '-p allowed_hosts:="[\'cell-pc\', \'cell-pc.local\']"')
        self.allowed_hosts = tuple(hosts)
        for name, allowed in (('layout', LAYOUTS), ('fold_inactive', FOLDS)):
            if self._param(name) not in allowed:
                raise DashboardConfigError(f'{name} must be one of {", ".join(allowed)}, '
                                           f'not {self._param(name)!r}')
        planner = self._param('planner').rstrip('/') or DEFAULT_PLANNER
        if not planner.startswith('/'):    # relative: in the dashboard's own namespace
            planner = f'{self.get_namespace().rstrip("/")}/{planner}'
        return planner

    def _create_endpoints(self) -> None:
        try:
            self.client = PlannerClient(self, self.planner, graph=True,
                                        watch_period=WATCH_PERIOD)
        except NameValidationException as err:
            raise DashboardConfigError(f'planner {self.planner!r} is not a node name: '
                                       f'{err}') from None
        self.client.on_feasible = self._on_feasible
        self.client.on_assignments = self._on_assignments
        self.client.on_event = self._on_event
        # The picture's feed: the structure, and the state of each of its items.
        self.client.on_graph = self._on_graph
        self.client.follow(GRAPH_STATE, self._on_graph_state)
        self.create_timer(WATCH_PERIOD, self._watch)

    def _param(self, name: str):
        return self.get_parameter(name).value

    def attach(self, server) -> None:
        """The web server to tell about every change."""
        self._server = server

    def _changed(self) -> None:
        if self._server is not None:
            self._server.changed()

    # ------------------------------------------------------------------------------------
    # what the planner publishes
    def _on_feasible(self, doc: dict) -> None:
        with self._lock:
            self._feasible = doc
            self._connected = True
        self._changed()
        self._request_plan()

    def _on_assignments(self, doc: dict) -> None:
        with self._lock:
            self._assignments = doc
        self._changed()

    def _on_graph(self, doc: dict) -> None:
        with self._lock:
            self._graph = doc
        self._changed()

    def _on_graph_state(self, doc: dict) -> None:
        with self._lock:
            self._graph_state = doc
        self._changed()

    def _on_event(self, event: dict) -> None:
        # Bounded: on a huge graph one event may list thousands of effects.
        event = summarise_event({**event, 'received_at': time.time()})
        with self._lock:
            self._events.append(event)
        self._changed()

    def _request_plan(self) -> None:
        """Ask for the plan of the latest revision, one request at a time."""
        with self._lock:
            revision = (self._feasible or {}).get('revision')
            if (self._plan_in_flight or revision is None
                    or (self._plan or {}).get('revision') == revision
                    or not self.client.service(GET_PLAN).service_is_ready()):
                return
            self._plan_in_flight = True
        self.client.call(GET_PLAN).add_done_callback(self._on_plan)

    def _on_plan(self, future) -> None:
        try:
            response = future.result()
            plan = json.loads(response.message) if response is not None else None
        except Exception:  # noqa: B902 - a failed call (or a bad answer) is asked again
            plan = None
        with self._lock:
            self._plan_in_flight = False
            if isinstance(plan, dict):
                plan.pop('feasible', None)   # the page has it from ~/feasible
                self._plan = plan
        self._changed()
        self._request_plan()   # a newer revision may have come in meanwhile

    def _watch(self) -> None:
        """Whether the planner is there (its state, its events), and whether it takes
        failure reports."""
        self.client.watch()
        connected = self.client.present
        events = self.client.hears_events()
        failures = self.client.takes('failed')
        with self._lock:
            now = (connected, events, failures)
            changed = now != (self._connected, self._events_connected,
                              self._failures_supported)
            self._connected, self._events_connected, self._failures_supported = now
        if changed:
            self._changed()
        self._request_plan()

    # ------------------------------------------------------------------------------------
    # PlannerLink, called from the web server's thread
    def snapshot(self) -> dict:
        """The planner's latest documents (see `PlannerLink.snapshot`)."""
        with self._lock:
            return {'planner': self.planner, 'connected': self._connected,
                    'events_connected': self._events_connected,
                    'failures_supported': self._failures_supported,
                    'feasible': self._feasible, 'assignments': self._assignments,
                    'plan': self._plan, 'events': list(self._events)[-100:],
                    'graph': self._graph, 'graph_state': self._graph_state}

    def report(self, kind: str, item: dict) -> Future:
        """Send one report item; the future gets the planner's event for it."""
        from ..web.server import PlannerUnavailable
        topic = self.client.topic(REPORT_TOPIC[kind])
        if not self.client.takes(kind):
            if kind == 'failed':
                raise PlannerUnavailable(f'{self.planner} does not take failure reports '
                                         f'(nothing subscribes to {topic})')
            raise PlannerUnavailable(f'no planner listens on {topic}')
        answer: Future = Future()

        def answered(future: Future) -> None:
            try:
                _settle(answer, future.result())
            except Exception as err:  # noqa: B902 - the planner went: told to the page
                if not answer.done():
                    answer.set_exception(PlannerUnavailable(str(err)))

        self.client.report(kind, item).future.add_done_callback(answered)
        return answer

    def trigger(self, service: str) -> Future:
        """Call the planner's undo or reset; the future gets (success, event)."""
        from ..web.server import PlannerUnavailable
        client = self.client.service(service)
        if not client.service_is_ready():
            raise PlannerUnavailable(f'{client.srv_name} is not offered')
        result: Future = Future()

        def answered(call) -> None:
            try:
                response = call.result()
                event = json.loads(response.message)
            except Exception as err:  # noqa: B902 - told to the page, not raised here
                event = {'accepted': False, 'reason': f'{service} failed: {err}'}
                response = None
            _settle(result, (bool(response is not None and response.success), event))

        self.client.call(service).add_done_callback(answered)
        return result


def refuse_token_parameter(node: Node) -> None:
    """Refuse a `token` parameter (the dashboard once took one): any DDS peer could read it
    with GetParameters. It is declared only to be looked at, and undeclared at once, so it
    is never readable while the dashboard runs."""
    node.declare_parameter('token', '', ParameterDescriptor(dynamic_typing=True))
    given = node.get_parameter('token').value
    node.undeclare_parameter('token')
    if given not in ('', None):
        raise DashboardConfigError(
            'the token parameter is not taken any more (any ROS node could read it): put '
            'the token in a file only you can read (chmod 600 FILE) and give -p '
            f'token_file:=FILE, or set {TOKEN_ENV}')


def read_token_file(path: str) -> str:
    """The token in `path`: a regular file of this user's that no one else may read;
    DashboardConfigError saying what to change otherwise."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, 'O_NOFOLLOW', 0))
    except OSError as err:
        raise DashboardConfigError(f'token_file {path}: {err.strerror}') from None
    with os.fdopen(fd, 'rb') as stream:
        info = os.fstat(stream.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise DashboardConfigError(f'token_file {path} is not a regular file')
        if info.st_uid != os.getuid():
            raise DashboardConfigError(f'token_file {path} belongs to another user')
        if info.st_mode & 0o077:
            raise DashboardConfigError(
                f'token_file {path} may be read by others (mode '
                f'{stat.S_IMODE(info.st_mode):04o}): chmod 600 {path}')
        data = stream.read(4097)
    try:
        return checked_token(data.decode('utf-8'), f'token_file {path}')
    except UnicodeDecodeError:
        raise DashboardConfigError(f'token_file {path} is not UTF-8 text') from None


def checked_token(text: str, where: str) -> str:
    """A token as read (one line, surrounding white space dropped)."""
    token = text.strip()
    if not token:
        raise DashboardConfigError(f'{where} holds no token')
    if len(token) > 4096 or not token.isprintable() or any(c.isspace() for c in token):
        raise DashboardConfigError(f'{where}: the token must be one word of printable '
                                   'characters, at most 4096')
    return token


def dashboard_token(host: str, token_file: str) -> tuple[str, str]:
    """The token and where it came from: the token file, else $ANDOR_DASHBOARD_TOKEN
    (taken out of the environment, so that no subprocess inherits it), else none on
    loopback and a new random one elsewhere ('made')."""
    from ..web.server import server_token
    from_env = os.environ.pop(TOKEN_ENV, '')
    if token_file:
        return read_token_file(token_file), f'token_file {token_file}'
    if from_env:
        return checked_token(from_env, TOKEN_ENV), TOKEN_ENV
    token = server_token(host, '')
    return token, 'made' if token else ''


def _server_settings(node: DashboardNode) -> dict:
    """Host, port, token, layout of the web server, the token made where one is needed.
    Raises DashboardConfigError on a token file it cannot use."""
    host = node.get_parameter('host').value
    token, source = dashboard_token(host, node.get_parameter('token_file').value)
    return {'host': host, 'port': node.get_parameter('port').value,
            'token': token, 'token_source': source,
            'allowed_hosts': node.allowed_hosts,
            'layout': node.get_parameter('layout').value,
            'max_picture_items': node.get_parameter('max_picture_items').value,
            'fold_inactive': node.get_parameter('fold_inactive').value}


USAGE = f"""usage: dashboard [--ros-args -p planner:=/andor_planner -p host:=127.0.0.1
                           -p port:=8080 -p token_file:=FILE
                           -p allowed_hosts:="['cell-pc']" ...]

A web page for a running planner: the task as a picture with its plan, progress and events
(http://HOST:PORT/), and a console per agent (http://HOST:PORT/agent/NAME) with Done, Can't
do it and Undo. Parameters: planner (the planner node's name), host (127.0.0.1; another
address requires a token for anything that changes state), port (8080), token_file (a file
of mode 0600 holding the token; or set {TOKEN_ENV}), allowed_hosts, layout, fold_inactive,
max_picture_items. See docs/dashboard.md."""


def main(args: Optional[list[str]] = None) -> int:
    """Run the dashboard until SIGINT/SIGTERM; exit 1 when it cannot serve."""
    argv = sys.argv[1:] if args is None else list(args)[1:]
    own = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    if '-h' in own or '--help' in own:
        print(USAGE)
        return 0
    logger = rclpy.logging.get_logger(NODE_NAME)
    try:
        from ..web.server import DashboardServer
    except ModuleNotFoundError as err:
        logger.fatal(f'the dashboard needs the {err.name} Python package: pip install aiohttp '
                     '(or apt-get install python3-aiohttp)')
        return 1
    rclpy.init(args=args)
    try:
        node = DashboardNode()
    except DashboardConfigError as err:
        logger.fatal(f'not started: {err}')
        rclpy.try_shutdown()
        return 1
    except KeyboardInterrupt:
        ignore_late_interrupts()
        rclpy.try_shutdown()
        return 0
    try:
        settings = _server_settings(node)
        source = settings.pop('token_source')
        server = DashboardServer(node, log=node.get_logger().info, **settings)
    except (DashboardConfigError, ValueError) as err:
        node.get_logger().fatal(f'not started: {err}')
        node.destroy_node()
        rclpy.try_shutdown()
        return 1
    node.attach(server)
    try:
        server.start()
    except OSError as err:
        node.get_logger().fatal(f'cannot serve on {settings["host"]}:{settings["port"]}: '
                                f'{err.strerror or err}; choose another with -p port:=N '
                                '(-p host:=ADDRESS)')
        node.destroy_node()
        rclpy.try_shutdown()
        return 1
    if source == 'made':
        # The terminal only: the ROS logger also writes to /rosout and to a log file.
        sys.stderr.write(f'dashboard token (shown once; not logged): {settings["token"]}\n'
                         f'open {server.url}?token={settings["token"]}\n')
        sys.stderr.flush()
    needs = '' if not source else (
        '; changes need the token shown on the terminal' if source == 'made'
        else f'; changes need the token of {source}')
    node.get_logger().info(f'dashboard of {node.planner} on {server.url} (agents\' '
                           f'consoles: {server.url}agent/<name>{needs})')
    try:
        return spin_until_shutdown(node, lambda: rclpy.spin(node))
    finally:
        server.stop()


if __name__ == '__main__':
    sys.exit(main())
