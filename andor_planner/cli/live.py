"""The live `andor` commands, against a running planner node: status, report, fail,
availability, undo, reset, plan --live, watch. All go through `andor_planner.client`, which
imports rclpy: this module is imported only when one of them runs."""
from __future__ import annotations

from collections import deque
import contextlib
import json
import sys
from typing import Iterator, Optional

from ..core.reports import parse_availability, parse_report
from ..core.problems import ReportFormatError
from .exits import EXIT_FAILED, EXIT_OK, Failure, NoPlannerExit, UsageError
from .state_view import event_text, plan_lines, SHOWN_EVENTS, status_lines, watch_line, watch_panel


@contextlib.contextmanager
def _planner_client(args, **options) -> Iterator:
    """A `BlockingClient` of the planner named by --node, each wait giving up after
    --timeout; its errors become exit codes (3: no planner answered, 2: a name that cannot
    be one)."""
    from ..client import BlockingClient, NoPlannerError, PlannerNameError
    try:
        client = BlockingClient(args.node, args.timeout, **options)
    except PlannerNameError as err:
        raise UsageError(str(err)) from None
    try:
        yield client
    except NoPlannerError as err:
        raise NoPlannerExit(str(err)) from None
    finally:
        client.close()


def _interface():
    from ..ros import interface
    return interface


def _print_event(event: dict, as_json: bool) -> int:
    """Print the planner's answer; exit 0 if it accepted, 1 (the reason on stderr) if not."""
    if as_json:
        print(json.dumps(event, indent=1))
    elif event.get('accepted'):
        print(event_text(event))
    else:
        print(f'andor: {event_text(event)}', file=sys.stderr)
    return EXIT_OK if event.get('accepted') else EXIT_FAILED


def _report_payload(args, extra: Optional[dict] = None) -> dict:
    """The JSON object a report carries, checked here as the planner would read it, so a
    name it could never accept is a usage error before anything is sent."""
    payload = {'name': args.name}
    if args.graph is not None:
        payload['graph'] = args.graph
    if args.agent is not None:
        payload['agent'] = args.agent
    try:
        parse_report(json.dumps(payload))
    except ReportFormatError as err:
        raise UsageError(str(err)) from None
    payload.update(extra or {})
    return payload


def cmd_status(args) -> int:
    with _planner_client(args) as client:
        feasible, assignments = client.state()
    if args.json:
        print(json.dumps(feasible, indent=1))
    else:
        print('\n'.join(status_lines(feasible, assignments)))
    return EXIT_OK


def cmd_report(args) -> int:
    payload = _report_payload(args)
    with _planner_client(args, follow_state=False) as client:
        event = client.report(args.kind, payload)
    return _print_event(event, args.json)


def cmd_fail(args) -> int:
    payload = _report_payload(args, {'reason': args.reason} if args.reason else None)
    with _planner_client(args, follow_state=False) as client:
        event = client.report('failed', payload)
    return _print_event(event, args.json)


def cmd_availability(args) -> int:
    payload = {'agent': args.agent_name, 'available': args.available}
    if args.reason:
        payload['reason'] = args.reason
    try:
        parse_availability(json.dumps(payload))
    except ReportFormatError as err:
        raise UsageError(str(err)) from None
    with _planner_client(args, follow_state=False) as client:
        event = client.report('availability', payload)
    return _print_event(event, args.json)


def _trigger(args, service: str) -> int:
    with _planner_client(args, follow_state=False) as client:
        response = client.call(service)
    try:
        event = json.loads(response.message)
    except ValueError:
        event = None
    if not isinstance(event, dict):
        event = {'accepted': response.success, 'action': service,
                 'reason': response.message}
    return _print_event(event, args.json)


def cmd_undo(args) -> int:
    return _trigger(args, _interface().UNDO)


def cmd_reset(args) -> int:
    return _trigger(args, _interface().RESET)


def live_plan(args) -> int:
    given = [option for option, value in (('FILE', args.file),
                                          ('--agents-file', args.agents_file),
                                          ('--human-suffix', args.human_suffix),
                                          ('--auto-solve-parents', args.auto_solve_parents))
             if value] + (['--lower-leaves'] if args.lower_leaves != 'auto' else [])
    if given:
        raise UsageError(f'plan --live asks the running planner; {", ".join(given)} '
                         'belong to a plan from a file')
    with _planner_client(args, follow_state=False) as client:
        response = client.call(_interface().GET_PLAN)
    try:
        doc = json.loads(response.message)
    except ValueError:
        doc = None
    if not response.success or not isinstance(doc, dict):
        raise Failure(f'the planner did not give its plan: {response.message}')
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        print('\n'.join(plan_lines(doc)))
    return EXIT_FAILED if doc.get('dead_end') else EXIT_OK


class _Watch:
    """What `andor watch` has seen: the latest state, the last events, what to redraw."""

    def __init__(self, planner: str, lines: bool):
        self.planner = planner
        self.lines = lines
        self.feasible: Optional[dict] = None
        self.assignments: Optional[dict] = None
        self.events: deque = deque(maxlen=SHOWN_EVENTS)
        self.states_shown = 0
        self.changed = False
        self.gone = False

    def on_state(self, feasible: dict, assignments: dict) -> None:
        if feasible is self.feasible and assignments is self.assignments:
            return
        self.feasible, self.assignments = feasible, assignments
        self.gone = False
        self.states_shown += 1
        self.changed = True
        if self.lines:
            print(watch_line(feasible, assignments), flush=True)

    def on_event(self, event: dict) -> None:
        self.events.append(event)
        self.changed = True
        if self.lines:
            print(f'event {event_text(event)}', flush=True)

    def planner_present(self, present: bool) -> None:
        if present or self.gone or self.feasible is None:
            return
        self.gone = True
        self.changed = True
        if self.lines:
            print(f'{self.planner} is gone; waiting for it to come back', flush=True)

    def panel(self):
        if self.gone:
            from rich.console import Group
            from rich.text import Text
            return Group(Text(f'{self.planner} is gone; waiting for it to come back',
                              style='bold red'),
                         watch_panel(self.planner, self.feasible, self.assignments,
                                     self.events))
        return watch_panel(self.planner, self.feasible, self.assignments, self.events)


def cmd_watch(args) -> int:
    count = 1 if args.once else args.count
    lines = args.lines or not sys.stdout.isatty()
    if not lines:
        try:
            from rich.console import Console
            from rich.live import Live
        except ImportError:     # pragma: no cover - rich is a dependency of the package
            print('andor: rich is not installed; printing line by line', file=sys.stderr)
            lines = True
    from ..client import PlannerChange
    with _planner_client(args) as client:
        view = _Watch(client.planner, lines)
        follower = client.client
        follower.on_state, follower.on_event = view.on_state, view.on_event
        follower.on_presence = lambda change: view.planner_present(
            change is not PlannerChange.GONE)
        if not client.spin_until(lambda: view.feasible is not None):
            raise client.no_planner(f'nothing on {follower.topic(_interface().FEASIBLE)}')

        def run(redraw) -> None:
            while count is None or view.states_shown < count:
                client.spin_once()
                if view.changed:
                    view.changed = False
                    redraw()

        try:
            if lines:
                run(lambda: None)
            else:
                with Live(view.panel(), console=Console(), auto_refresh=False) as live:
                    run(lambda: live.update(view.panel(), refresh=True))
        except KeyboardInterrupt:
            pass        # Ctrl-C is how a watch ends
    return EXIT_OK
