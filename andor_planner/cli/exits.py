"""The `andor` command's exit codes, defaults, and the errors that end a command with one."""
from __future__ import annotations

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NO_PLANNER = 0, 1, 2, 3
#: What --node and --timeout default to (the planner's own default name: interface.py,
#: which imports rclpy, so the offline commands cannot read it from there).
DEFAULT_NODE = '/andor_planner'
DEFAULT_TIMEOUT = 10.0


class Failure(Exception):
    """An ordinary error: print it, exit 1, no traceback."""


class UsageError(Exception):
    """The command line asks for something that cannot be done: print it, exit 2."""


class NoPlannerExit(Exception):
    """No planner answered in time: print what may help, exit 3."""
