"""The `andor` command line.

Offline, on graph files: validate, show, plan, simulate, replay, dot, generate. Live, against
a running planner node: status, report, fail, undo, reset, plan --live, watch.

Exit codes: 0 fine (a report accepted), 1 the graph has errors, a run ends in a dead end or
the planner rejected the report (the reason is printed), 2 bad usage, 3 no planner answered
in time. Only the live commands load rclpy, and only when they run.
"""
from __future__ import annotations

import argparse
from collections import deque
import contextlib
import json
import os
import random
import sys
from typing import Any, Callable, Iterator, Optional, Sequence

from . import __version__
from .core.agents import agent_config, AgentConfig, AgentsFileError
from .core.costs import cost_json, format_cost
from .core.documents import dumps, item_json, plan_document
from .core.dot import to_dot
from .core.generate import write_table
from .core.graph import check_graph, load_graph, TaskGraph
from .core.items import HYPERARC, LOWER_LEAVES_MODES, NODE
from .core.journal import GraphRef, read_journal, replay
from .core.planner import Planner
from .core.policy import POLICIES
from .core.problems import AndOrError, JournalError, ReportFormatError
from .core.reports import parse_availability, parse_report
from .core.session import Session
from .state_view import (event_text, plan_lines, SHOWN_EVENTS, status_lines, watch_line,
                         watch_panel)

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NO_PLANNER = 0, 1, 2, 3
#: What --node and --timeout default to (the planner's own default name: interface.py,
#: which imports rclpy, so the offline commands cannot read it from there).
DEFAULT_NODE = '/andor_planner'
DEFAULT_TIMEOUT = 10.0


class _Failure(Exception):
    """An ordinary error: print it, exit 1, no traceback."""


class _Usage(Exception):
    """The command line asks for something that cannot be done: print it, exit 2."""


class _NoPlanner(Exception):
    """No planner answered in time: print what may help, exit 3."""


def _fmt(cost) -> str:
    return 'null' if cost_json(cost) is None else format_cost(cost)


def _load(path: str, quiet: bool = False, allow_outside: bool = False) -> TaskGraph:
    graph, problems = check_graph(path, allow_outside=allow_outside)
    errors = [p for p in problems if p.is_error]
    if errors or graph is None:
        for p in problems:
            print(p, file=sys.stderr)
        raise _Failure(f'{path}: {len(errors)} error(s); nothing was loaded '
                       f'(run "andor validate {path}" for details)')
    if not quiet:
        for p in problems:
            print(p, file=sys.stderr)
    return graph


def _agents(args) -> AgentConfig:
    try:
        return agent_config(getattr(args, 'agents_file', None),
                            human_suffix=args.human_suffix, where='--human-suffix')
    except AgentsFileError as err:
        raise _Failure(str(err)) from None


def _planner(args, quiet: bool = False) -> Planner:
    graph = _load(args.file, quiet, args.allow_lower_outside)
    return Planner(graph, _agents(args), auto_solve_parents=args.auto_solve_parents,
                   lower_leaves=args.lower_leaves)


# ---------------------------------------------------------------------------------------
def cmd_validate(args) -> int:
    everything = []
    failed = False
    for path in args.files:
        graph, problems = check_graph(path, allow_outside=args.allow_lower_outside)
        everything.extend(problems)
        errors = sum(p.is_error for p in problems)
        warnings = len(problems) - errors
        failed |= errors > 0 or graph is None
        if args.json:
            continue
        for p in problems:
            print(p)
        if graph is not None and not errors:
            print(f'{path}: ok: {len(graph.instances)} graph instance(s), {len(graph.nodes)} '
                  f'nodes, {len(graph.arcs)} hyper-arcs'
                  + (f', {warnings} warning(s)' if warnings else ''))
        else:
            print(f'{path}: {errors} error(s), {warnings} warning(s); not loadable')
    if args.json:
        print(json.dumps([p.as_dict() for p in everything], indent=1))
    return EXIT_FAILED if failed else EXIT_OK


def cmd_show(args) -> int:
    planner = _planner(args, quiet=args.json)
    g = planner.graph
    per_agent: dict[str, int] = {}
    for agent in planner.arc_agent:
        per_agent[agent] = per_agent.get(agent, 0) + 1
    doc = {
        'graph': g.top.scope,
        'file': g.path,
        'files': len(g.files),
        'instances': len(g.instances),
        'nodes': len(g.nodes),
        'hyperarcs': len(g.arcs),
        'depth': g.depth,
        'best_cost': cost_json(planner.remaining_cost),
        'agents': per_agent,
        'warnings': len(g.warnings),
        'instance_list': [{'graph': i.scope, 'file': i.file, 'nodes': len(i.nodes),
                           'hyperarcs': len(i.arcs)} for i in g.instances],
    }
    if args.json:
        print(json.dumps(doc, indent=1))
        return EXIT_OK
    print(f'graph:      {doc["graph"]} ({g.path})')
    print(f'files:      {doc["files"]}')
    print(f'instances:  {doc["instances"]} (depth {doc["depth"]})')
    print(f'nodes:      {doc["nodes"]} over all instances')
    print(f'hyper-arcs: {doc["hyperarcs"]} over all instances')
    print(f'best cost:  {_fmt(planner.remaining_cost)}')
    print('agents:     ' + ', '.join(f'{a} ({n} arcs)' for a, n in per_agent.items()))
    shown = g.instances[:40]
    width = max(len(i.scope) for i in shown)
    for inst in shown:
        print(f'  {inst.scope:<{width}}  {len(inst.nodes):>5} nodes {len(inst.arcs):>5} '
              f'hyper-arcs  {inst.file}')
    if len(g.instances) > len(shown):
        print(f'  ... and {len(g.instances) - len(shown)} more instances (see --json)')
    return EXIT_OK


def cmd_plan(args) -> int:
    if args.live:
        return _live_plan(args)
    if not args.file:
        raise _Usage('plan needs a graph FILE, or --live to ask a running planner')
    planner = _planner(args, quiet=args.json)
    doc = plan_document(planner)
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        print('\n'.join(plan_lines(doc)))
    return EXIT_FAILED if doc['dead_end'] else EXIT_OK


def _failure_plan(args, graph: TaskGraph) -> set[tuple[str, str]]:
    """The arcs --fail names, as (scope, name); each must exist."""
    planned = set()
    for scoped in args.fail or ():
        scope, _, name = scoped.rpartition(':')
        if (scope, name) not in graph.arc_index:
            known = ', '.join(f'{graph.scope_of_arc(a)}:{graph.arcs[a].name}'
                              for a in graph.arcs_by_name.get(name, [])[:4])
            raise _Usage(f'--fail {scoped}: no hyper-arc {name!r} in graph {scope or "?"}; '
                         'write SCOPE:ARC' + (f', e.g. {known}' if known else
                                              ' (see "andor show --json" for the scopes)'))
        planned.add((scope, name))
    return planned


def _print_step(as_json: bool, planner: Planner, step: int, feasible: list, choice: tuple,
                fails: bool) -> None:
    """One step of a simulated run: what was offered and what the client did."""
    item = choice[0]
    if as_json:
        print(dumps({'step': step,
                     'feasible': [item_json(planner, i, c) for i, c in feasible],
                     'chosen': item_json(planner, item, choice[1]),
                     'outcome': 'failed' if fails else 'done'}))
        return
    top = planner.graph.top.scope
    shown = ', '.join(f'{"N" if i.kind == NODE else "H"} '
                      f'{i.name if i.scope == top else i.scoped_name} {_fmt(c)}'
                      for i, c in feasible)
    print(f'step {step} feasible: {shown}  -> {"FAILS" if fails else "solve"} '
          f'{item.kind} {item.name}')


def cmd_simulate(args) -> int:
    graph = _load(args.file, quiet=args.json, allow_outside=args.allow_lower_outside)
    to_fail = _failure_plan(args, graph)
    session = Session(graph, _agents(args), auto_solve_parents=args.auto_solve_parents,
                      lower_leaves=args.lower_leaves, journal_file=args.journal,
                      failures_to_block=args.failures_to_block,
                      log=lambda message: print(message, file=sys.stderr),
                      graph_loader=lambda path: load_graph(
                          path, allow_outside=args.allow_lower_outside))
    if session.journal_error:
        session.close()
        raise _Failure(f'{session.journal_error}; fix the path or leave out --journal')
    # The journal may have resumed the run on the graph it had switched to.
    graph, planner = session.graph, session.planner
    rng = random.Random(args.seed)
    step = failures = 0
    limit = 4 * (len(graph.nodes) + len(graph.arcs)) + 10
    while not planner.solved and not planner.dead_end and step < limit:
        feasible = planner.feasible()
        choice = POLICIES[args.policy](feasible, rng)
        if choice is None:
            break
        item = choice[0]
        fails = item.kind == HYPERARC and (
            (item.scope, item.name) in to_fail
            or (args.fail_rate > 0 and rng.random() < args.fail_rate))
        to_fail.discard((item.scope, item.name))
        _print_step(args.json, planner, step, feasible, choice, fails)
        if fails:
            outcome = session.report_failure(item.name, item.scope,
                                             reason='simulated failure')
            failures += 1
        else:
            outcome = session.report(item.kind, item.name, item.scope)
        if not outcome.accepted:  # pragma: no cover - the planner offered it
            raise _Failure(f'the planner rejected an offered item: {outcome.reason}')
        step += 1
    summary = {'solved': planner.solved, 'steps': step, 'failures': failures,
               'dead_end': planner.dead_end, 'dead_end_reason': planner.dead_end_reason(),
               'remaining_cost': cost_json(planner.remaining_cost)}
    session.close()
    failed = f' ({failures} failed)' if failures else ''
    if args.json:
        print(dumps(summary))
    elif planner.solved:
        print(f'solved in {step} steps{failed}')
    else:
        print(f'dead end after {step} steps{failed}: {summary["dead_end_reason"]}')
    return EXIT_OK if planner.solved else EXIT_FAILED


def cmd_replay(args) -> int:
    try:
        contents = read_journal(args.journal)
    except JournalError as err:
        raise _Failure(str(err)) from None
    if contents.header is None:
        raise _Failure(f'{args.journal}: empty or missing journal')
    for warning in contents.warnings:
        print(warning, file=sys.stderr)
    # The graph the run is on: the header's, or the last run-time switch's.
    graph_file = args.graph or contents.graph.file
    if not graph_file:
        raise _Failure('the journal does not name its graph file; pass --graph FILE')
    graph = _load(graph_file, quiet=True, allow_outside=args.allow_lower_outside)
    options = contents.header.options
    reason = contents.mismatch(GraphRef.of(graph), options)
    if reason is not None:
        raise _Failure(f'{args.journal} {reason}')
    # The agents the journal recorded, unless the command line names others.
    if args.agents_file or args.human_suffix is not None or contents.header.agents is None:
        agents = _agents(args)
    else:
        agents = contents.header.agents
    planner = Planner(graph, agents, auto_solve_parents=options.auto_solve_parents,
                      lower_leaves=options.lower_leaves,
                      failures_to_block=options.failures_to_block)
    applied = replay(planner, contents.run_entries, lambda m: print(m, file=sys.stderr))
    doc = plan_document(planner)
    doc['journal_entries'] = applied
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        print(f'{args.journal}: {applied} entries replayed on {graph_file}')
        print(f'solved: {doc["solved"]}, dead end: {doc["dead_end"]}, remaining cost: '
              f'{_fmt(planner.remaining_cost)}, progress {doc["progress"]["done"]}/'
              f'{doc["progress"]["done"] + doc["progress"]["remaining"]}')
        for item in doc['feasible']:
            print(f'  feasible {item["kind"]:<8} {item["graph"]} {item["name"]} cost '
                  f'{_fmt(item["cost"])}')
    return EXIT_OK


def cmd_dot(args) -> int:
    planner = _planner(args, quiet=True)
    text = to_dot(planner)
    if args.output:
        with open(args.output, 'w', encoding='utf-8') as stream:
            stream.write(text)
    else:
        sys.stdout.write(text)
    return EXIT_OK


def cmd_generate(args) -> int:
    top = write_table(args.output, args.legs, args.hierarchical)
    print(top)
    return EXIT_OK


# ---------------------------------------------------------------------------------------
# The live commands: a client of the running planner node (rclpy, imported only here).
@contextlib.contextmanager
def _planner_client(args) -> Iterator:
    """A `PlannerClient` of the planner named by --node, giving up after --timeout; its
    errors become exit codes (3: no planner answered, 2: a name that cannot be one)."""
    from .ros.planner_client import NoPlannerError, PlannerClient, PlannerNameError
    try:
        client = PlannerClient(args.node, args.timeout)
    except PlannerNameError as err:
        raise _Usage(str(err)) from None
    try:
        yield client
    except NoPlannerError as err:
        raise _NoPlanner(str(err)) from None
    finally:
        client.close()


def _interface():
    from .ros import interface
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
        raise _Usage(str(err)) from None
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
    interface = _interface()
    topic = interface.SOLVED_NODES if args.kind == 'node' else interface.SOLVED_HYPERARCS
    payload = _report_payload(args)
    with _planner_client(args) as client:
        event = client.report(topic, payload)
    return _print_event(event, args.json)


def cmd_fail(args) -> int:
    payload = _report_payload(args, {'reason': args.reason} if args.reason else None)
    with _planner_client(args) as client:
        event = client.report(_interface().FAILED_HYPERARCS, payload)
    return _print_event(event, args.json)


def cmd_availability(args) -> int:
    payload = {'agent': args.agent_name, 'available': args.available}
    if args.reason:
        payload['reason'] = args.reason
    try:
        parse_availability(json.dumps(payload))
    except ReportFormatError as err:
        raise _Usage(str(err)) from None
    with _planner_client(args) as client:
        event = client.report(_interface().AGENT_AVAILABILITY, payload)
    return _print_event(event, args.json)


def _trigger(args, service: str) -> int:
    with _planner_client(args) as client:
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


def _live_plan(args) -> int:
    given = [option for option, value in (('FILE', args.file),
                                          ('--agents-file', args.agents_file),
                                          ('--human-suffix', args.human_suffix),
                                          ('--auto-solve-parents', args.auto_solve_parents))
             if value] + (['--lower-leaves'] if args.lower_leaves != 'auto' else [])
    if given:
        raise _Usage(f'plan --live asks the running planner; {", ".join(given)} '
                     'belong to a plan from a file')
    with _planner_client(args) as client:
        response = client.call(_interface().GET_PLAN)
    try:
        doc = json.loads(response.message)
    except ValueError:
        doc = None
    if not response.success or not isinstance(doc, dict):
        raise _Failure(f'the planner did not give its plan: {response.message}')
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
    feasible_topic = _interface().FEASIBLE
    with _planner_client(args) as client:
        view = _Watch(client.planner, lines)
        client.follow(view.on_state, view.on_event)
        if not client.spin_until(lambda: view.feasible is not None):
            raise client.no_planner(f'nothing on {client.topic(feasible_topic)}')

        def run(redraw) -> None:
            while count is None or view.states_shown < count:
                client.spin_once()
                view.planner_present(
                    client.node.count_publishers(client.topic(feasible_topic)) > 0)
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


# ---------------------------------------------------------------------------------------
def _argument_type(convert: Callable[[str], Any], what: str, accept: Callable[[Any], bool],
                   rule: str) -> Callable[[str], Any]:
    """An argparse `type=`: `convert` the text (else "'x' is not <what>"), then check it
    (else `rule`, said as the reason)."""
    def parse(text: str) -> Any:
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not {what}') from None
        if not accept(value):
            raise argparse.ArgumentTypeError(rule)
        return value
    return parse


_positive = _argument_type(int, 'an integer', lambda v: v >= 1, 'must be at least 1')
_probability = _argument_type(float, 'a number', lambda v: 0.0 <= v <= 1.0,
                              'must be between 0 and 1')
_seconds = _argument_type(float, 'a number of seconds', lambda v: 0 < v < float('inf'),
                          'must be a positive number of seconds')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='andor', description='Load, check and plan hierarchical AND/OR task graphs '
        '(the planning core of the andor_planner ROS 2 package).',
        epilog='Exit codes: 0 fine (a report accepted), 1 the graph has errors, the run ends '
        'in a dead end or the planner rejected the report, 2 bad usage, 3 no planner '
        'answered in time.')
    parser.add_argument('--version', action='version', version=f'andor {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)

    def allow_outside(p: argparse.ArgumentParser) -> None:
        p.add_argument('--allow-lower-outside', action='store_true',
                       help='read lower-level graphs from outside the top graph\'s folder '
                       '(by default only that folder and its subfolders are read)')

    def planner_options(p: argparse.ArgumentParser, file_required: bool = True) -> None:
        p.add_argument('file', metavar='FILE', help='top-level graph file',
                       nargs=None if file_required else '?')
        allow_outside(p)
        p.add_argument('--agents-file', metavar='YAML', help='assign arcs to agents')
        p.add_argument('--human-suffix', metavar='SUFFIX', default=None,
                       help='arcs whose name ends in this are the human\'s (default _human)')
        p.add_argument('--lower-leaves', choices=LOWER_LEAVES_MODES, default='auto',
                       help='auto: leaves of a lower graph are solved when it becomes active; '
                       'report: the client reports them (the reference\'s behaviour)')
        p.add_argument('--auto-solve-parents', action='store_true',
                       help='solve the parent of a solved arc at once instead of waiting for '
                       'a node report')

    p = sub.add_parser('validate', help='check graph files; print every problem',
                       description='Check graph files and every lower-level file they name. '
                       'Prints every problem with file:line:column; exit 1 on errors.')
    p.add_argument('files', nargs='+', metavar='FILE')
    allow_outside(p)
    p.add_argument('--json', action='store_true', help='print the problems as a JSON list')
    p.set_defaults(run=cmd_validate)

    p = sub.add_parser('show', help='counts, depth, instances, agents, best cost')
    planner_options(p)
    p.add_argument('--json', action='store_true')
    p.set_defaults(run=cmd_show)

    def live_options(p: argparse.ArgumentParser) -> None:
        p.add_argument('--node', metavar='NAME', default=DEFAULT_NODE,
                       help=f'the planner node (default {DEFAULT_NODE})')
        p.add_argument('--timeout', metavar='SECONDS', type=_seconds,
                       default=DEFAULT_TIMEOUT, help='give up (exit 3) when the planner has '
                       f'not answered within this time (default {DEFAULT_TIMEOUT:g})')

    p = sub.add_parser('plan', help='the least-cost plan from the initial state, or the '
                       'running planner\'s (--live)',
                       description='The least-cost plan: of FILE from its initial state, or '
                       'with --live the running planner\'s (its ~/get_plan service).')
    planner_options(p, file_required=False)
    p.add_argument('--live', action='store_true', help='ask the running planner (no FILE)')
    live_options(p)
    p.add_argument('--json', action='store_true')
    p.set_defaults(run=cmd_plan)

    p = sub.add_parser('simulate', help='play the protocol to the end, print each step',
                       description='Play the report protocol against the planner with a '
                       'client policy until the graph is solved or a dead end is reached.')
    planner_options(p)
    p.add_argument('--policy', choices=('cheapest', 'random'), default='cheapest',
                   help='cheapest: least cost, nodes before arcs on ties, then file order; '
                   'random: any feasible item')
    p.add_argument('--seed', type=int, default=0, help='seed of the random policy')
    p.add_argument('--journal', metavar='FILE', help='journal the run (resumes if it is a '
                   'journal of this graph; any other file there is moved aside untouched)')
    p.add_argument('--fail', action='append', metavar='SCOPE:ARC',
                   help='the simulated executor reports this hyper-arc as failed the first '
                   'time it is chosen, then goes on (repeatable), e.g. '
                   'TableAssembly:h1:ConnectLegPlate:h2')
    p.add_argument('--fail-rate', type=_probability, default=0.0, metavar='P',
                   help='each chosen hyper-arc fails with probability P (seeded by --seed)')
    p.add_argument('--failures-to-block', type=_positive, default=1, metavar='N',
                   help='failures after which a hyper-arc is blocked (default 1)')
    p.add_argument('--json', action='store_true', help='one JSON object per step, then a '
                   'summary line')
    p.set_defaults(run=cmd_simulate)

    p = sub.add_parser('replay', help='print the state a journal leads to')
    p.add_argument('journal', metavar='JOURNAL')
    p.add_argument('--graph', metavar='FILE', help='graph file (default: the one the '
                   'journal names)')
    p.add_argument('--agents-file', metavar='YAML', help='agents (default: the ones the '
                   'journal recorded)')
    p.add_argument('--human-suffix', metavar='SUFFIX', default=None)
    allow_outside(p)
    p.add_argument('--json', action='store_true')
    p.set_defaults(run=cmd_replay)

    p = sub.add_parser('dot', help='Graphviz DOT of the graph in its initial state')
    planner_options(p)
    p.add_argument('-o', '--output', metavar='FILE.dot')
    p.set_defaults(run=cmd_dot)

    p = sub.add_parser('generate', help='write a generated graph family')
    gen = p.add_subparsers(dest='family', metavar='FAMILY', required=True)
    t = gen.add_parser('table', help='the table assembly of the T-RO paper',
                       description='Flat: 3N+3 nodes, 5N+2 arcs, 4^N solution trees. '
                       'Hierarchical: one arc per leg refined by basic_connection.txt.')
    t.add_argument('--legs', type=_positive, required=True, metavar='N')
    t.add_argument('--hierarchical', action='store_true')
    t.add_argument('-o', '--output', metavar='DIR', default='.',
                   help='folder to write into (default: current folder)')
    t.set_defaults(run=cmd_generate)

    # The live commands, against a running planner node.
    p = sub.add_parser('status', help='the running planner\'s state',
                       description='The running planner\'s state: progress, remaining cost, '
                       'next action per agent, what is feasible now.')
    live_options(p)
    p.add_argument('--json', action='store_true', help='print the latest ~/feasible document')
    p.set_defaults(run=cmd_status)

    def report_options(p: argparse.ArgumentParser) -> None:
        p.add_argument('--graph', metavar='SCOPE', help='the graph instance of the item, e.g. '
                       'TableAssembly:h1:ConnectLegPlate (needed when the name is ambiguous)')
        p.add_argument('--agent', metavar='AGENT', help='who did it')
        live_options(p)
        p.add_argument('--json', action='store_true', help='print the planner\'s event')

    p = sub.add_parser('report', help='report a node or hyper-arc solved to the running '
                       'planner', description='Report a node (perception confirms it) or a '
                       'hyper-arc (an agent did it) solved, and print the planner\'s answer. '
                       'Exit 0 accepted, 1 rejected (with the reason).')
    p.add_argument('kind', choices=('node', 'hyperarc'))
    p.add_argument('name', metavar='NAME')
    report_options(p)
    p.set_defaults(run=cmd_report)

    p = sub.add_parser('fail', help='report that a hyper-arc could not be done',
                       description='Tell the running planner that an agent tried hyper-arc '
                       'NAME and could not do it (~/failed_hyperarcs), and print its answer.')
    p.add_argument('name', metavar='NAME')
    p.add_argument('--reason', metavar='TEXT', help='why it failed (for people)')
    report_options(p)
    p.set_defaults(run=cmd_fail)

    p = sub.add_parser('availability', help='mark an agent available or unavailable',
                       description='Tell the running planner that an agent has left the cell '
                       '(--unavailable: its arcs are not assigned, and solutions through them '
                       'cost infinity) or is back (--available), and print its answer.')
    p.add_argument('agent_name', metavar='AGENT')
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument('--unavailable', dest='available', action='store_false')
    which.add_argument('--available', dest='available', action='store_true')
    p.add_argument('--reason', metavar='TEXT', help='why (for people), e.g. "on a call"')
    live_options(p)
    p.add_argument('--json', action='store_true', help='print the planner\'s event')
    p.set_defaults(run=cmd_availability)

    for name, what in (('undo', 'take back the last accepted report'),
                       ('reset', 'start the task over')):
        p = sub.add_parser(name, help=f'{what} (the running planner)',
                           description=f'{what[0].upper()}{what[1:]} on the running planner '
                           f'(its ~/{name} service) and print its answer.')
        live_options(p)
        p.add_argument('--json', action='store_true', help='print the planner\'s event')
        p.set_defaults(run=cmd_undo if name == 'undo' else cmd_reset)

    p = sub.add_parser('watch', help='follow the running planner live',
                       description='Follow the running planner: progress, next action per '
                       'agent, what is feasible, the last events. On a terminal the view is '
                       'redrawn in place; into a pipe or with --lines, one line per state and '
                       'per event. Ctrl-C ends it.')
    live_options(p)
    ends = p.add_mutually_exclusive_group()
    ends.add_argument('--once', action='store_true', help='show the current state and exit')
    ends.add_argument('--count', metavar='N', type=_positive, default=None,
                      help='exit after showing N states (the current one included)')
    p.add_argument('--lines', action='store_true', help='line by line even on a terminal')
    p.set_defaults(run=cmd_watch)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except _Failure as err:
        print(f'andor: {err}', file=sys.stderr)
        return EXIT_FAILED
    except _Usage as err:
        print(f'andor {args.command}: {err}', file=sys.stderr)
        return EXIT_USAGE
    except _NoPlanner as err:
        print(f'andor: {err}', file=sys.stderr)
        return EXIT_NO_PLANNER
    except BrokenPipeError:  # pragma: no cover - `andor ... | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except (AndOrError, OSError) as err:
        print(f'andor: {err}', file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
