"""How the planner opens the files a user names (graph, agents and journal files).

Only regular files are read, and reading never blocks and never takes more than a limit:

* the path is looked at (``stat``) before it is opened, so a named pipe, a device, a socket
  or a directory is refused without an ``open`` that could wait for a writer forever;
* it is opened with ``O_NONBLOCK`` and checked again on the descriptor (the path may have
  been swapped between the look and the open);
* the size is checked before anything is read, and the read stops one byte past the limit
  whatever the size said (a file can grow while it is read).
"""
from __future__ import annotations

import os
import stat
from typing import Optional

from .problems import AndOrError


class FileRefused(AndOrError):
    """A file that is not read: not a regular file, too large, or the system said no. The
    message is a sentence about the file without its path (callers put the path first)."""


def kind_of(mode: int) -> str:
    """What a file is, for a message: 'a directory', 'a named pipe (FIFO)', ..."""
    for test, name in ((stat.S_ISDIR, 'a directory'), (stat.S_ISFIFO, 'a named pipe (FIFO)'),
                       (stat.S_ISCHR, 'a character device'), (stat.S_ISBLK, 'a block device'),
                       (stat.S_ISSOCK, 'a socket'), (stat.S_ISLNK, 'a symbolic link')):
        if test(mode):
            return name
    return 'not a regular file'


def not_regular(mode: int, limit: Optional[int] = None) -> str:
    """The sentence that refuses a file which is not a regular file."""
    why = 'a pipe or a device can block the reader'
    if limit is not None:
        why += f', or hold more than the limit of {limit} bytes'
    return f'it is {kind_of(mode)}, not a regular file; only regular files are read ({why})'


def open_regular(path: str, flags: int = os.O_RDONLY, *, follow_symlinks: bool = True,
                 limit: Optional[int] = None) -> int:
    """Open a regular file without blocking and return its descriptor; raise FileRefused
    (or OSError from the open itself: the caller words it)."""
    look = os.stat if follow_symlinks else os.lstat
    mode = look(path).st_mode
    if stat.S_ISLNK(mode):
        raise FileRefused('it is a symbolic link; name the file itself')
    if not stat.S_ISREG(mode):
        raise FileRefused(not_regular(mode, limit))
    extra = os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC
    if not follow_symlinks:
        extra |= os.O_NOFOLLOW
    descriptor = os.open(path, flags | extra)
    mode = os.fstat(descriptor).st_mode
    if not stat.S_ISREG(mode):
        os.close(descriptor)
        raise FileRefused(not_regular(mode, limit))
    return descriptor


def read_descriptor(descriptor: int, limit: int, what: str) -> bytes:
    """Read a whole regular file from its descriptor (from its start), at most `limit`
    bytes; raise FileRefused above it."""
    size = os.fstat(descriptor).st_size
    if size > limit:
        raise FileRefused(f'the file is {size} bytes, above the limit of {limit} bytes for '
                          f'{what}')
    pieces = []
    total = 0
    # In pieces: one read of the whole limit would allocate it for every small file.
    while total <= limit:
        piece = os.pread(descriptor, max(size + 1, 1 << 16), total)
        if not piece:
            break
        pieces.append(piece)
        total += len(piece)
    if total > limit:
        raise FileRefused(f'the file holds more than the limit of {limit} bytes for {what}')
    return b''.join(pieces)


def read_regular_file(path: str, limit: int, what: str) -> bytes:
    """The bytes of a regular file of at most `limit` bytes (`what` names the kind of file
    in messages: 'a graph file'). Raises FileRefused with a sentence saying why not."""
    try:
        descriptor = open_regular(path, limit=limit)
    except OSError as err:
        raise FileRefused(f'cannot read the file: {err.strerror}') from None
    except FileRefused as err:
        raise FileRefused(f'cannot read the file: {err}') from None
    try:
        return read_descriptor(descriptor, limit, what)
    except OSError as err:
        raise FileRefused(f'cannot read the file: {err.strerror}') from None
    finally:
        os.close(descriptor)
