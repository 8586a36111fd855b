"""How the planner's JSON documents read in a terminal: `andor status`, `plan`, `watch`.

Works on the documents only (``~/feasible``, ``~/assignments``, ``~/events``, the plan), as a
client receives them, so it serves the live verbs and the offline `andor plan` alike and
needs no ROS. The live panel of `andor watch` is drawn with rich.
"""
from __future__ import annotations

from typing import Iterable, Optional

from ..core.costs import format_cost

#: Rows of the feasible set and of the event log shown before "... and N more".
SHOWN_FEASIBLE = 12
SHOWN_EVENTS = 8
_BAR_WIDTH = 30


def cost_text(value) -> str:
    """A JSON cost as people read it: ``3``, ``2.5``, ``none`` (no solution has it); the
    core's one cost formatter."""
    return format_cost(value)


def item_text(item: dict) -> str:
    """``hyperarc TableAssembly:h1:ConnectLegPlate:h2``: what a report would name."""
    return f'{item.get("kind", "?")} {item.get("graph")}:{item.get("name")}'


def progress_of(doc: dict) -> tuple[int, int]:
    """(steps done, steps in all) of a feasible or plan document."""
    progress = doc.get('progress') or {}
    done = int(progress.get('done', 0))
    return done, done + int(progress.get('remaining', 0))


def run_state(doc: dict) -> str:
    """``solved``, ``dead end: <reason>`` or ``in progress``."""
    if doc.get('solved'):
        return 'solved'
    if doc.get('dead_end'):
        return f'dead end: {doc.get("dead_end_reason")}'
    return 'in progress'


def progress_bar(done: int, total: int, width: int = _BAR_WIDTH) -> str:
    """``[#########.....]``: a bar in plain characters, for logs and pipes."""
    filled = round(width * done / total) if total else width
    return '[' + '#' * filled + '.' * (width - filled) + ']'


def next_actions(assignments: Optional[dict]) -> list[tuple[str, Optional[dict]]]:
    """(agent, the hyper-arc it should do now or None) in the planner's agent order."""
    if not assignments:
        return []
    return list((assignments.get('assignments') or {}).items())


def action_text(action: Optional[dict]) -> str:
    """An agent's next action as ``scope:arc (cost N)``, or ``-`` for none."""
    if action is None:
        return '-'
    return f'{action.get("graph")}:{action.get("name")} (cost {cost_text(action.get("cost"))})'


def status_lines(feasible: dict, assignments: Optional[dict]) -> list[str]:
    """The planner's state for `andor status`."""
    done, total = progress_of(feasible)
    percent = f' ({100 * done // total}%)' if total else ''
    lines = [f'{feasible.get("graph")} (revision {feasible.get("revision")}): '
             f'{run_state(feasible)}',
             f'progress: {progress_bar(done, total)} {done}/{total} steps{percent}, '
             f'remaining cost {cost_text(feasible.get("remaining_cost"))}']
    actions = next_actions(assignments)
    if actions:
        width = max(len(agent) for agent, _ in actions)
        lines.append('next action:')
        lines += [f'  {agent:<{width}}  {action_text(action)}' for agent, action in actions]
    items = feasible.get('feasible') or []
    lines.append('feasible now:' if items else 'feasible now: nothing')
    for item in items[:SHOWN_FEASIBLE]:
        who = f' by {item["agent"]}' if item.get('agent') else ''
        lines.append(f'  {item_text(item)}{who}  cost {cost_text(item.get("cost"))}')
    if len(items) > SHOWN_FEASIBLE:
        lines.append(f'  ... and {len(items) - SHOWN_FEASIBLE} more (andor status --json)')
    return lines


def plan_lines(doc: dict) -> list[str]:
    """A plan document as `andor plan` prints it (dead end: its reason)."""
    if doc.get('dead_end'):
        return [f'dead end: {doc.get("dead_end_reason")}']
    steps = doc.get('steps') or []
    lines = [f'{doc.get("graph")}: {len(steps)} steps, remaining cost '
             f'{_plan_cost(doc.get("remaining_cost"))}']
    for number, step in enumerate(steps, start=1):
        who = f' by {step.get("agent")}' if step.get('kind') == 'hyperarc' else ''
        now = '  (feasible now)' if step.get('feasible') else ''
        lines.append(f'{number:4}. {step.get("kind"):<8} {step.get("graph")} '
                     f'{step.get("name")}{who} cost {_plan_cost(step.get("cost"))}{now}')
    return lines


def _plan_cost(value) -> str:
    # `andor plan` has always printed an unreachable cost as JSON's null.
    return 'null' if value is None else cost_text(value)


def event_text(event: dict) -> str:
    """One event on one line: ``rev 7 accepted hyperarc h2 (TableAssembly:h1:...)``."""
    action = event.get('action')
    if event.get('accepted'):
        verdict = 'accepted'
    else:
        code = event.get('code')
        verdict = f'rejected ({code})' if code else 'rejected'
    what = ' '.join(str(part) for part in (action, event.get('name')) if part)
    where = f' in {event["graph"]}' if event.get('graph') else ''
    by = f' by {event["agent"]}' if event.get('agent') else ''
    reason = event.get('reason')
    tail = f': {reason}' if reason and reason != 'accepted' else ''
    effects = event.get('effects') or []
    if effects:
        tail += ' [' + '; '.join(effects) + ']'
    return f'rev {event.get("revision")} {verdict} {what}{where}{by}{tail}'


def watch_line(feasible: dict, assignments: Optional[dict]) -> str:
    """One state on one line, for `andor watch` into a pipe or a log."""
    done, total = progress_of(feasible)
    agents = ', '.join(f'{agent}: {action_text(action)}'
                       for agent, action in next_actions(assignments))
    return (f'rev {feasible.get("revision")} {progress_bar(done, total)} {done}/{total} '
            f'{run_state(feasible)}, remaining cost '
            f'{cost_text(feasible.get("remaining_cost"))}' + (f'; {agents}' if agents else ''))


def watch_panel(planner: str, feasible: Optional[dict], assignments: Optional[dict],
                events: Iterable[dict]):
    """The live view of `andor watch` on a terminal: progress bar, next action per agent,
    what is feasible, the last events (a rich renderable)."""
    # Imported here: only `watch` on a terminal draws with rich; every other command and
    # the line-by-line view stay quick to start.
    from rich.console import Group
    from rich.panel import Panel
    from rich.progress_bar import ProgressBar
    from rich.table import Table
    from rich.text import Text

    if feasible is None:
        return Panel(Text(f'waiting for {planner} ...'), title='andor watch')
    done, total = progress_of(feasible)
    state = run_state(feasible)
    style = 'bold green' if feasible.get('solved') else (
        'bold red' if feasible.get('dead_end') else 'bold')
    head = Table.grid(padding=(0, 1))
    head.add_row(ProgressBar(total=max(total, 1), completed=done if total else 1, width=40,
                             complete_style='green', finished_style='bold green'),
                 Text(f'{done}/{total} steps'),
                 Text(f'remaining cost {cost_text(feasible.get("remaining_cost"))}'),
                 Text(state, style=style))

    agents = Table(title='next action', title_justify='left', expand=True)
    agents.add_column('agent', style='bold')
    agents.add_column('hyper-arc')
    agents.add_column('cost', justify='right')
    for agent, action in next_actions(assignments):
        if action is None:
            agents.add_row(agent, Text('-', style='dim'), '')
        else:
            agents.add_row(agent, f'{action.get("graph")}:{action.get("name")}',
                           cost_text(action.get('cost')))

    offered = Table(title='feasible now', title_justify='left', expand=True)
    for column in ('kind', 'item', 'agent'):
        offered.add_column(column)
    offered.add_column('cost', justify='right')
    items = feasible.get('feasible') or []
    for item in items[:SHOWN_FEASIBLE]:
        offered.add_row(item.get('kind', ''), f'{item.get("graph")}:{item.get("name")}',
                        item.get('agent') or '', cost_text(item.get('cost')))
    if len(items) > SHOWN_FEASIBLE:
        offered.add_row('', Text(f'... and {len(items) - SHOWN_FEASIBLE} more', style='dim'),
                        '', '')

    log = Table(title='last events', title_justify='left', expand=True, show_header=False)
    log.add_column('event')
    shown = list(events)[-SHOWN_EVENTS:]
    for event in shown:
        log.add_row(Text(event_text(event),
                         style='green' if event.get('accepted') else 'red'))
    if not shown:
        log.add_row(Text('none since the watch started', style='dim'))
    return Panel(Group(head, agents, offered, log),
                 title=f'{feasible.get("graph")} at {planner}, revision '
                       f'{feasible.get("revision")}')
