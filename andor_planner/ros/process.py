"""How a node of this package lives as a process: ROS start-up with clear errors, the spin,
and the one shutdown path.

Both the planner node and the example executor start with `init_ros` and end with
`spin_until_shutdown`: a bad ``--ros-args`` (a missing or broken params file, say) is one
line saying what is wrong, and SIGINT/SIGTERM is an ordinary end, exit code 0, never a
traceback.
"""
from __future__ import annotations

import os
import re
import signal
import time
from typing import Callable, Mapping, Optional, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
import rclpy.logging
from rclpy.node import Node

from ..core.problems import AndOrError
# The deferred imports are a room of their own; a node's main calls them through here.
from .deferred_imports import (DeferredModule, defer_unused_imports, PARTLY_USED,  # noqa: F401
                               UNUSED_IMPORTS)

#: Exit code of a process whose command line cannot be used (as argparse's).
EXIT_USAGE = 2


class RosArgumentsError(AndOrError):
    """The ROS arguments of the command line cannot be used; the message says why."""


#: The highest ROS domain id: Fast DDS works its ports out from the id, and above this
#: they do not fit (rcl takes the id; the node's participant then fails to be made).
MAX_DOMAIN_ID = 232


def domain_id_problem(environ: Optional[Mapping[str, str]] = None) -> Optional[str]:
    """What is wrong with ``ROS_DOMAIN_ID`` (one line), or None when it is unset, empty or
    a number from 0 to 232."""
    value = (os.environ if environ is None else environ).get('ROS_DOMAIN_ID', '')
    if not value.strip():
        return None
    if value.strip().isdigit() and value.strip().isascii() and \
            int(value) <= MAX_DOMAIN_ID:
        return None
    return (f'ROS_DOMAIN_ID={value!r} is not a ROS domain: give a number from 0 to '
            f'{MAX_DOMAIN_ID} (the same in every shell of the cell), or unset it')


def own_arguments(argv: Sequence[str]) -> list[str]:
    """The arguments of a command line (program name first) outside its ``--ros-args``
    sections (each ends at ``--`` or at the end), as rcl splits them. Read here rather
    than with rclpy's remove_ros_args, which fails on a params file it cannot parse
    before `init_ros` could say why."""
    own, in_ros_args = [], False
    for token in list(argv)[1:]:
        if token == '--ros-args':
            in_ros_args = True
        elif in_ros_args and token == '--':
            in_ros_args = False
        elif not in_ros_args:
            own.append(token)
    return own


def refuse_own_arguments(argv: Sequence[str], prog: str, usage: str,
                         parameters: Sequence[str] = (),
                         aliases: Optional[Mapping[str, str]] = None,
                         logger: Optional[str] = None) -> Optional[int]:
    """A node's own command line, everything outside ``--ros-args``: a node without
    options of its own takes none. ``-h``/``--help`` prints `usage` (exit code 0); any
    other argument is refused, with the ROS parameter it may have meant (exit code 2).
    None: nothing of its own, start. `parameters` are the node's parameter names;
    `aliases` map an option (``--graph``) or ``''`` (a bare word) to one of them. The
    refusal is logged by `logger` (default `prog`), as the node's other start-up errors."""
    own = own_arguments(argv)
    if not own:
        return None
    if '-h' in own or '--help' in own:
        print(usage)
        return 0
    rclpy.logging.get_logger(logger or prog).fatal(
        f'not started: unknown argument(s) {" ".join(repr(a) for a in own)}; '
        + _parameter_hint(prog, own, parameters, aliases or {})
        + f' (`{prog} --help`)')
    return EXIT_USAGE


def _parameter_hint(prog: str, own: list[str], parameters: Sequence[str],
                    aliases: Mapping[str, str]) -> str:
    """``set parameters as ROS arguments: prog --ros-args -p port:=18152``."""
    first = own[0]
    option, _, value = first.partition('=')
    if not first.startswith('-'):
        name, value = aliases.get('', ''), first
    else:
        name = aliases.get(option, option.lstrip('-').replace('-', '_'))
        if not value and len(own) > 1 and not own[1].startswith('-'):
            value = own[1]
    if name in parameters:
        return (f'parameters are ROS arguments: {prog} --ros-args -p '
                f'{name}:={value or "VALUE"}')
    return (f'{prog} takes its settings as ROS parameters: {prog} --ros-args -p NAME:=VALUE'
            + (f' ({", ".join(parameters)})' if parameters else ''))


#: How long a starting planner looks for another of its name on the domain: discovery on
#: one machine takes under 0.4 s as a rule (2.5 s was seen under load).
TWIN_WAIT = 1.0


def running_twin(name: str, topic: str, wait: float = TWIN_WAIT) -> Optional[str]:
    """Why a node `name` (remapped as the command line says) must not start: another node
    of its fully qualified name publishes its latched `topic` on the domain; None when
    none does. Looks with a hidden probe of that very name, gone when this returns: for
    `wait` seconds for a publisher, then, if there is one, for its latest message. A
    planner killed a moment ago is still listed until its lease ends (about 20 s) but
    sends nothing, so a restart is not refused."""
    from std_msgs.msg import String
    from .interface import LATCHED_QOS, planner_topic
    probe = Node(name, start_parameter_services=False, enable_rosout=False)
    try:
        qualified = probe.get_fully_qualified_name()
        watched = planner_topic(qualified, topic)
        deadline = time.monotonic() + wait
        while probe.count_publishers(watched) == 0:
            if time.monotonic() >= deadline:
                return None
            time.sleep(0.05)
        heard: list[object] = []
        probe.create_subscription(String, watched, heard.append, LATCHED_QOS)
        deadline = time.monotonic() + 2 * wait
        while not heard and time.monotonic() < deadline:
            rclpy.spin_once(probe, timeout_sec=0.05)
        if not heard:
            return None
        domain = os.environ.get('ROS_DOMAIN_ID') or '0'
        return (f'another {qualified} is running on ROS domain {domain} (it publishes '
                f'{watched}); stop it, or start this one under another name or namespace '
                '(--ros-args -r __ns:=/cell2)')
    finally:
        probe.destroy_node()


def init_ros(args: Optional[Sequence[str]]) -> None:
    """`rclpy.init`, with the domain id and the command line's params files checked first
    so that a bad ``ROS_DOMAIN_ID``, or a missing or unreadable params file, or one that
    is not YAML, is named with the reason; anything else rcl refuses is raised with rcl's
    text, without its source locations. Raises RosArgumentsError."""
    problem = domain_id_problem()
    if problem is not None:
        raise RosArgumentsError(problem)
    for path in params_files(args or []):
        _check_params_file(path)
    try:
        rclpy.init(args=args)
    except RuntimeError as err:
        # rclpy's RCLError and UnknownROSArgsError are RuntimeErrors of its C extension.
        if type(err).__name__ == 'UnknownROSArgsError':
            # Its text is the Python repr of the list of arguments.
            unknown = re.findall(r"'([^']*)'", str(err)) or [str(err)]
            raise RosArgumentsError('unknown ROS argument(s): ' + ' '.join(unknown)
                                    + ' (see `--ros-args --help`)') from None
        raise RosArgumentsError(_rcl_text(str(err))) from None


def params_files(args: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of a command line's ``--ros-args`` sections."""
    found, in_ros_args = [], False
    tokens = iter(args)
    for token in tokens:
        if token == '--ros-args':
            in_ros_args = True
        elif token == '--':
            in_ros_args = False
        elif in_ros_args and token == '--params-file':
            path = next(tokens, None)
            if path is not None:
                found.append(path)
    return found


def _check_params_file(path: str) -> None:
    import yaml
    try:
        with open(path, encoding='utf-8') as stream:
            yaml.safe_load(stream)
    except OSError as err:
        raise RosArgumentsError(f'params file {path}: cannot read it: {err.strerror}') \
            from None
    except UnicodeDecodeError:
        raise RosArgumentsError(f'params file {path}: not UTF-8 text') from None
    except yaml.YAMLError as err:
        where = getattr(err, 'problem_mark', None)
        line = f':{where.line + 1}:{where.column + 1}' if where is not None else ''
        problem = getattr(err, 'problem', None) or str(err)
        raise RosArgumentsError(f'params file {path}{line}: not valid YAML: {problem}') \
            from None


def _rcl_text(message: str) -> str:
    """rcl's error text without the C source locations it appends (``, at file.c:12``)."""
    message = re.sub(r',? at /\S+:\d+', '', message)
    return message.removeprefix('failed to initialize rcl: ').strip()


def ignore_late_interrupts() -> None:
    """Call once the spin has ended: the KeyboardInterrupt of the same SIGINT is dropped.

    rclpy's signal handler shuts the context down, which ends the spin, and chains to
    Python's, which raises KeyboardInterrupt at some later bytecode: in the clean-up, or
    after it, and the process would die of SIGINT instead of exiting 0. Python drops a
    pending signal whose handler has become SIG_IGN.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def spin_until_shutdown(node: Node, spin: Callable[[], None]) -> int:
    """Run `spin` until it returns or SIGINT/SIGTERM ends it, then clean up; return 0.

    The one shutdown path of every node in the package: a signal is an ordinary end, not
    an error, and must leave no traceback and exit code 0.
    """
    try:
        spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: B902
        # A signal shuts the context down from another thread; the executor, caught
        # between its check of the context and building its wait set, raises an RCLError
        # ("the given context is not valid"). That is the shutdown, not a failure.
        if rclpy.ok():
            raise
    finally:
        ignore_late_interrupts()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
