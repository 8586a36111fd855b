"""Reading report payloads: what perception and executors send on the solved_* topics.

A payload is a bare name (``h2``), a JSON string (``"h2"``), a JSON object
(``{"name": "h2", "graph": "TableAssembly:h1:ConnectLegPlate", "agent": "robot"}``) or a JSON
list of those. A payload that is not of this form is rejected as a whole, before any item of
it is applied.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
import re
import unicodedata
from typing import Optional, Union

from .problems import ReportFormatError

#: Payloads above this size are rejected unread.
MAX_REPORT_BYTES = 64 * 1024
#: At most this many items in one list.
MAX_REPORT_ITEMS = 1000
#: Names are tokens of a graph file; nothing longer is meaningful. The loader refuses
#: longer node, arc and graph names, so every item can be named in a report.
MAX_NAME_LENGTH = 512
#: The reason of a failure or an availability change: a sentence, not a document.
MAX_REASON_LENGTH = 500
#: A scope joins the graph and arc names from the top graph down (``Top:h1:Lower:h3:Low``),
#: so it grows with the depth of the hierarchy: 16 KiB names a scope thousands of levels
#: deep. The loader refuses a hierarchy with a longer scope (its items could not be named).
MAX_SCOPE_LENGTH = 16 * 1024
#: JSON nested deeper than this is refused before it is parsed: a report is two levels
#: deep, a journal line three, and the parser recurses once per level.
MAX_JSON_NESTING = 32

_KEYS = ('name', 'graph', 'agent')
_FAILURE_KEYS = _KEYS + ('reason',)


@dataclass(frozen=True, slots=True)
class ReportRequest:
    """One item of a report, not yet resolved against the graph."""

    name: str
    graph: Optional[str] = None
    agent: Optional[str] = None
    #: Why it failed (failure reports only).
    reason: str = ''


@dataclass(frozen=True, slots=True)
class AvailabilityRequest:
    """An agent leaves the cell or comes back."""

    agent: str
    available: bool
    reason: str = ''


def unprintable_at(value: str) -> Optional[int]:
    """Where a name holds its first whitespace or control character (a zero-width space,
    a tab, ...), or None: the rule of every name a report carries, which the loader also
    applies to every name of a graph file."""
    # Every whitespace character but the plain space is unprintable (str.isprintable).
    if value.isprintable() and ' ' not in value:
        return None
    return next(i for i, c in enumerate(value) if c == ' ' or not c.isprintable())


def describe_character(char: str) -> str:
    """A character for a message: its code point and Unicode name (U+200B ZERO WIDTH
    SPACE), never the character itself (it may not show)."""
    name = unicodedata.name(char, '')
    if not name and unicodedata.category(char) == 'Cc':
        name = 'a control character'
    return f'U+{ord(char):04X}' + (f' ({name})' if name else '')


def _check_token(value: object, key: str, where: str, limit: int = MAX_NAME_LENGTH) -> str:
    if not isinstance(value, str):
        raise ReportFormatError(f'{where}: "{key}" must be a string, not '
                                f'{type(value).__name__}')
    if not value:
        raise ReportFormatError(f'{where}: "{key}" is empty')
    if len(value) > limit:
        raise ReportFormatError(f'{where}: "{key}" is {len(value)} characters long (limit '
                                f'{limit})')
    if unprintable_at(value) is not None:
        raise ReportFormatError(f'{where}: "{key}" {_short(value)} contains whitespace or '
                                'control characters; graph names never do')
    return value


#: A JSON string (skipped whole: brackets inside it are text), or a bracket.
_JSON_STRUCTURE = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"?|[\[\]{}]')


def nesting_exceeds(text: str, limit: int = MAX_JSON_NESTING) -> bool:
    """Whether JSON text nests arrays and objects more than `limit` deep: a scan before
    parsing, as json.loads recurses once per level (deep input would end in a
    RecursionError, or in a stack overflow where the stack is smaller)."""
    if text.count('[') + text.count('{') <= limit:
        return False        # the common case, without a scan
    depth = 0
    for match in _JSON_STRUCTURE.finditer(text):
        bracket = match.group()
        if bracket in ('[', '{'):
            depth += 1
            if depth > limit:
                return True
        elif bracket in (']', '}'):
            depth -= 1
    return False


def _short(text: str) -> str:
    return repr(text if len(text) <= 40 else text[:37] + '...')


def _check_reason(value: object, where: str) -> str:
    if value is None:
        return ''
    if not isinstance(value, str):
        raise ReportFormatError(f'{where}: "reason" must be a string, not '
                                f'{type(value).__name__}')
    if len(value) > MAX_REASON_LENGTH:
        raise ReportFormatError(f'{where}: "reason" is {len(value)} characters long (limit '
                                f'{MAX_REASON_LENGTH}); say it in a sentence')
    return ' '.join(value.split())


def _check_keys(value: dict, allowed: tuple[str, ...], where: str) -> None:
    unknown = [k for k in value if k not in allowed]
    if unknown:
        hint = ' (write "graph" for the scope)' if 'scope' in unknown else ''
        shown = ', '.join(_short(str(k)) for k in unknown[:5])
        raise ReportFormatError(f'{where}: unknown key(s) {shown}{hint}; allowed keys are '
                                + ', '.join(allowed))


def _item(value: object, where: str, keys: tuple[str, ...] = _KEYS) -> ReportRequest:
    if isinstance(value, str):
        return ReportRequest(_check_token(value, 'name', where))
    if isinstance(value, dict):
        _check_keys(value, keys, where)
        if 'name' not in value:
            raise ReportFormatError(f'{where}: missing "name"')
        name = _check_token(value['name'], 'name', where)
        graph = value.get('graph')
        agent = value.get('agent')
        return ReportRequest(name,
                             None if graph is None else _check_token(graph, 'graph', where,
                                                                     MAX_SCOPE_LENGTH),
                             None if agent is None else _check_token(agent, 'agent', where),
                             _check_reason(value.get('reason'), where))
    raise ReportFormatError(f'{where}: expected a name or an object {{"name": ..., '
                            f'"graph": ...}}, not {type(value).__name__}')


def parse_availability(payload: Union[str, bytes]) -> AvailabilityRequest:
    """``{"agent": "human", "available": false, "reason": "stepped away"}``."""
    text = _text(payload)
    try:
        value = json.loads(text)
    except RecursionError:
        raise ReportFormatError('availability JSON is nested too deeply') from None
    except ValueError as err:
        raise ReportFormatError('an availability change is a JSON object {"agent": ..., '
                                f'"available": true|false, "reason": ...}}: {err}') from None
    if not isinstance(value, dict):
        raise ReportFormatError('an availability change is a JSON object {"agent": ..., '
                                '"available": true|false, "reason": ...}')
    _check_keys(value, ('agent', 'available', 'reason'), 'availability')
    if 'agent' not in value or not isinstance(value.get('available'), bool):
        raise ReportFormatError('availability: "agent" (a name) and "available" (true or '
                                'false) are required')
    return AvailabilityRequest(_check_token(value['agent'], 'agent', 'availability'),
                               value['available'],
                               _check_reason(value.get('reason'), 'availability'))


def _text(payload: Union[str, bytes]) -> str:
    """The payload as text, within the size limit."""
    if isinstance(payload, bytes):
        if len(payload) > MAX_REPORT_BYTES:
            raise ReportFormatError(f'report of {len(payload)} bytes is above the limit of '
                                    f'{MAX_REPORT_BYTES} bytes')
        try:
            payload = payload.decode('utf-8')
        except UnicodeDecodeError:
            raise ReportFormatError('report is not UTF-8 text') from None
    if len(payload) > MAX_REPORT_BYTES or len(payload.encode('utf-8', 'replace')) > \
            MAX_REPORT_BYTES:
        raise ReportFormatError(f'report is above the limit of {MAX_REPORT_BYTES} bytes')
    return payload


def parse_report(payload: Union[str, bytes], failure: bool = False) -> list[ReportRequest]:
    """Parse one payload into its items, or raise ReportFormatError saying why not. A
    `failure` report's objects may also carry a "reason"."""
    keys = _FAILURE_KEYS if failure else _KEYS
    text = _text(payload).strip()
    if not text:
        raise ReportFormatError('empty report: send a name, {"name": ..., "graph": ...} '
                                'or a list of them')
    if text[0] not in '[{"':
        return [ReportRequest(_check_token(text, 'name', 'report'))]
    if nesting_exceeds(text):
        raise ReportFormatError(f'report JSON is nested too deeply (more than '
                                f'{MAX_JSON_NESTING} levels)')
    try:
        value = json.loads(text)
    except RecursionError:
        raise ReportFormatError('report JSON is nested too deeply') from None
    except ValueError as err:
        raise ReportFormatError(f'report is not valid JSON: {err}') from None
    if isinstance(value, list):
        if not value:
            raise ReportFormatError('empty list: nothing to report')
        if len(value) > MAX_REPORT_ITEMS:
            raise ReportFormatError(f'report lists {len(value)} items; the limit is '
                                    f'{MAX_REPORT_ITEMS} per message')
        return [_item(v, f'item {i}', keys) for i, v in enumerate(value)]
    return [_item(value, 'report', keys)]
