"""The offline `andor` commands, on graph files: validate, show, plan, simulate, replay, dot,
generate (no ROS)."""
from __future__ import annotations

import json
import random
import sys

from ..core.agents import agent_config, AgentConfig, AgentsFileError
from ..core.costs import cost_json, format_cost
from ..core.documents import dumps, item_json, plan_document
from ..core.dot import to_dot
from ..core.generate import write_table
from ..core.graph import check_graph, load_graph, TaskGraph
from ..core.items import HYPERARC, NODE
from ..core.journal import GraphRef, read_journal, replay
from ..core.planner import Planner
from ..core.policy import POLICIES
from ..core.problems import JournalError
from ..core.session import Session
from .exits import EXIT_FAILED, EXIT_OK, Failure, UsageError
from .state_view import plan_lines


def _fmt(cost) -> str:
    return 'null' if cost_json(cost) is None else format_cost(cost)


def _load(path: str, quiet: bool = False, allow_outside: bool = False) -> TaskGraph:
    graph, problems = check_graph(path, allow_outside=allow_outside)
    errors = [p for p in problems if p.is_error]
    if errors or graph is None:
        for p in problems:
            print(p, file=sys.stderr)
        raise Failure(f'{path}: {len(errors)} error(s); nothing was loaded '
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
        raise Failure(str(err)) from None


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
        from .live import live_plan
        return live_plan(args)
    if not args.file:
        raise UsageError('plan needs a graph FILE, or --live to ask a running planner')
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
            raise UsageError(f'--fail {scoped}: no hyper-arc {name!r} in graph '
                             f'{scope or "?"}; write SCOPE:ARC'
                             + (f', e.g. {known}' if known else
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
        raise Failure(f'{session.journal_error}; fix the path or leave out --journal')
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
            raise Failure(f'the planner rejected an offered item: {outcome.reason}')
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
        raise Failure(str(err)) from None
    if contents.header is None:
        raise Failure(f'{args.journal}: empty or missing journal')
    for warning in contents.warnings:
        print(warning, file=sys.stderr)
    # The graph the run is on: the header's, or the last run-time switch's.
    graph_file = args.graph or contents.graph.file
    if not graph_file:
        raise Failure('the journal does not name its graph file; pass --graph FILE')
    graph = _load(graph_file, quiet=True, allow_outside=args.allow_lower_outside)
    options = contents.header.options
    reason = contents.mismatch(GraphRef.of(graph), options)
    if reason is not None:
        raise Failure(f'{args.journal} {reason}')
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
