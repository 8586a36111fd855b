"""The `andor` command line (`andor_planner.cli:main`, the console entry point).

Offline, on graph files: validate, show, plan, simulate, replay, dot, generate. Live, against
a running planner node: status, report, fail, undo, reset, plan --live, watch.

Exit codes: 0 fine (a report accepted), 1 the graph has errors, a run ends in a dead end or
the planner rejected the report (the reason is printed), 2 bad usage, 3 no planner answered
in time. Only the live commands load rclpy, and only when they run.
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Any, Callable, Optional, Sequence

from .. import __version__
from ..core.items import LOWER_LEAVES_MODES
from ..core.problems import AndOrError
from .exits import (DEFAULT_NODE, DEFAULT_TIMEOUT, EXIT_FAILED, EXIT_NO_PLANNER,  # noqa: F401
                    EXIT_OK, EXIT_USAGE, Failure, NoPlannerExit, UsageError)
from .offline import (cmd_dot, cmd_generate, cmd_plan, cmd_replay, cmd_show, cmd_simulate,
                      cmd_validate)


def _live(name: str) -> Callable[[Any], int]:
    """A live command, its module (and rclpy) imported only when it runs."""
    def run(args) -> int:
        from . import live
        return getattr(live, name)(args)
    return run


cmd_status, cmd_report, cmd_fail, cmd_availability, cmd_undo, cmd_reset, cmd_watch = (
    _live(name) for name in ('cmd_status', 'cmd_report', 'cmd_fail', 'cmd_availability',
                             'cmd_undo', 'cmd_reset', 'cmd_watch'))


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
    except Failure as err:
        print(f'andor: {err}', file=sys.stderr)
        return EXIT_FAILED
    except UsageError as err:
        print(f'andor {args.command}: {err}', file=sys.stderr)
        return EXIT_USAGE
    except NoPlannerExit as err:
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
