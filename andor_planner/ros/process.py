"""How a node of this package lives as a process: ROS start-up with clear errors, the spin,
and the one shutdown path.

Both the planner node and the example executor start with `init_ros` and end with
`spin_until_shutdown`: a bad ``--ros-args`` (a missing or broken params file, say) is one
line saying what is wrong, and SIGINT/SIGTERM is an ordinary end, exit code 0, never a
traceback.
"""
from __future__ import annotations

import re
import signal
from typing import Callable, Optional, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ..core.problems import AndOrError
# The deferred imports are a room of their own; a node's main calls them through here.
from .deferred_imports import (DeferredModule, defer_unused_imports, PARTLY_USED,  # noqa: F401
                               UNUSED_IMPORTS)

#: Exit code of a process whose command line cannot be used (as argparse's).
EXIT_USAGE = 2


class RosArgumentsError(AndOrError):
    """The ROS arguments of the command line cannot be used; the message says why."""


def init_ros(args: Optional[Sequence[str]]) -> None:
    """`rclpy.init`, with the command line's params files checked first so that a missing
    or unreadable one, or one that is not YAML, is named with the reason; anything else
    rcl refuses is raised with rcl's text, without its source locations. Raises
    RosArgumentsError."""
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
