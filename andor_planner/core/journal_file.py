"""The journal on disk: one planner's locked file, appended to entry by entry, cut back after
a failed write, started anew as a new segment at a reset or a graph switch, moved aside when
it must not be replayed."""
from __future__ import annotations

import contextlib
from dataclasses import replace
import errno
import fcntl
import itertools
import os
import stat
import time
from typing import Optional

from .file_access import kind_of
from .journal_codec import encode_entry, encode_header, Entry, JournalHeader
from .journal_replay import JournalContents, parse_journal
from .problems import JournalError


class JournalLocked(JournalError):
    """Another planner (a node, ``andor simulate``) holds the journal: a second one must
    not append to it."""


def move_aside(path: str, why: str) -> str:
    """Rename a journal that must not be replayed; return the new name. Raises JournalError
    when it cannot be renamed (then it must not be overwritten either)."""
    stamp = time.strftime('%Y%m%d-%H%M%S')
    target = f'{path}.{why}-{stamp}'
    n = 1
    while os.path.lexists(target):
        n += 1
        target = f'{path}.{why}-{stamp}-{n}'
    try:
        os.replace(path, target)
    except OSError as err:
        raise JournalError(f'cannot move journal {path} aside (it must not be replayed): '
                           f'{err.strerror}') from None
    return target


#: Opening retries when the journal is renamed between our open and our lock (its holder
#: started a segment, or moved it aside): the lock must be on the file that has the name.
_OPEN_ATTEMPTS = 5
_NO_WRITE = (errno.EACCES, errno.EPERM, errno.EROFS)


class JournalFile:
    """A journal on disk, held by this process from open to `close`.

    The lock is ``flock(LOCK_EX | LOCK_NB)`` on the file itself (any planner, any
    process): a second planner on the same journal gets JournalLocked at once, rather than
    interleaving its entries with ours. It is not a lock against other programs (an
    editor); `andor replay` reads without it. Only a regular file is taken, never through
    a symbolic link (whose target could be any file). Nothing here writes to a file that
    is not ours: `start` writes only into a file it creates (or an empty one), `resume_after`
    only after a header was recognised.

    Writes are unbuffered on purpose: a write that fails leaves nothing in a buffer that a
    later flush could still put in the file, and the file can be cut back to the last whole
    entry.
    """

    def __init__(self, path: str):
        self.path = path
        self._fd: Optional[int] = None
        self._end = 0
        self._write_error: Optional[str] = None
        self._moved = False
        #: Files a killed segment start left, removed on opening (for the log).
        self.removed_staged: tuple[str, ...] = ()
        self._open()

    # -- opening ---------------------------------------------------------------------------
    def _open(self) -> None:
        for _ in range(_OPEN_ATTEMPTS):
            try:
                before = os.lstat(self.path)
            except FileNotFoundError:
                return                       # nothing yet: `start` creates it
            except OSError as err:
                raise JournalError(f'cannot open journal {self.path}: {err.strerror}'
                                   ) from None
            self._check_kind(before.st_mode)
            descriptor = self._open_descriptor()
            if descriptor is None:
                continue
            after = os.fstat(descriptor)
            if not stat.S_ISREG(after.st_mode) or not _same(before, after):
                os.close(descriptor)
                continue
            try:
                _lock(descriptor, self.path)
            except JournalError:
                os.close(descriptor)
                raise
            try:
                now = os.lstat(self.path)
            except OSError:
                now = None
            if now is None or not _same(now, after):
                os.close(descriptor)         # renamed before we had it: open the new one
                continue
            self._fd = descriptor
            if self._write_error is None:
                self.removed_staged = self._remove_staged_leftovers()
            return
        raise JournalError(f'cannot open journal {self.path}: it kept being replaced while '
                           'it was opened')

    def _remove_staged_leftovers(self) -> tuple[str, ...]:
        """Remove the ``<journal>.next-*`` files of planners killed while starting a new
        segment (`start_segment` writes the new file under that name, then renames it).
        Only the planner holding the journal starts segments, and this one holds it now, so
        such a file is nobody's; one whose own lock is still held is left alone all the
        same. Best effort: a file that cannot be removed stays. Returns the names removed."""
        folder = os.path.dirname(os.path.abspath(self.path))
        prefix = os.path.basename(self.path) + '.next-'
        try:
            names = [name for name in os.listdir(folder) if name.startswith(prefix)]
        except OSError:
            return ()
        removed = []
        for name in sorted(names):
            staged = os.path.join(folder, name)
            try:
                descriptor = os.open(staged, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK
                                     | os.O_CLOEXEC)
            except OSError:
                continue                     # a link, or gone: not ours to remove
            try:
                if not stat.S_ISREG(os.fstat(descriptor).st_mode):
                    continue
                fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
                os.unlink(staged)
                removed.append(staged)
            except OSError:
                continue                     # held (BlockingIOError) or not removable
            finally:
                os.close(descriptor)
        return tuple(removed)

    def _check_kind(self, mode: int) -> None:
        if stat.S_ISLNK(mode):
            raise JournalError(f'journal {self.path} is a symbolic link; a journal is not '
                               'written through a link (its target could be any file): name '
                               'the file itself')
        if not stat.S_ISREG(mode):
            raise JournalError(f'journal {self.path} is not a regular file (it is '
                               f'{kind_of(mode)})')

    def _open_descriptor(self) -> Optional[int]:
        flags = os.O_NOFOLLOW | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC
        try:
            return os.open(self.path, os.O_RDWR | flags)
        except OSError as err:
            if err.errno in _NO_WRITE:
                # Read-only: replayed, then every change refused (the caller says so).
                self._write_error = f'cannot write journal {self.path}: {err.strerror}'
            elif err.errno == errno.ELOOP:
                raise JournalError(f'journal {self.path} is a symbolic link; name the file '
                                   'itself') from None
            elif err.errno == errno.ENOENT:
                return None
            else:
                raise JournalError(f'cannot open journal {self.path}: {err.strerror}'
                                   ) from None
        try:
            return os.open(self.path, os.O_RDONLY | flags)
        except OSError as err:
            raise JournalError(f'cannot read journal {self.path}: {err.strerror}') from None

    def read(self) -> JournalContents:
        """What the journal holds (empty when there is no file yet); raises JournalDamaged
        when it cannot be replayed, JournalError when it cannot be read."""
        if self._fd is None:
            return JournalContents(None, (), (), None)
        return parse_journal(self._fd, self.path)

    # -- deciding --------------------------------------------------------------------------
    def move_aside(self, why: str) -> str:
        """Rename the journal, untouched (this process still holds it until `start`)."""
        target = move_aside(self.path, why)
        self._moved = True
        return target

    def start(self, header: JournalHeader) -> None:
        """Begin a journal with `header`: in a new file (after `move_aside`, or where there
        was none), or in the empty file that is there. Raises JournalError."""
        try:
            folder = os.path.dirname(os.path.abspath(self.path))
            os.makedirs(folder, exist_ok=True)
            if self._fd is not None and not self._moved and os.fstat(self._fd).st_size == 0:
                if self._write_error:
                    raise JournalError(self._write_error)
                self._end = 0
                self._write(encode_header(header))
                return
            descriptor = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW
                                 | os.O_CLOEXEC, 0o644)
        except OSError as err:
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None
        try:
            _lock(descriptor, self.path)
        except JournalError:
            os.close(descriptor)
            raise
        self._replace_descriptor(descriptor)
        self._write_error = None
        try:
            self._write(encode_header(header))
        except OSError as err:
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None
        _sync_folder(folder)

    def resume_after(self, contents: JournalContents) -> None:
        """Go on after the last whole entry of `contents` (read from this file): a torn
        last line is cut off. Raises JournalError when the journal cannot be written."""
        if self._write_error:
            raise JournalError(self._write_error)
        try:
            if contents.torn_at is not None:
                os.ftruncate(self._fd, contents.torn_at)
            self._end = os.fstat(self._fd).st_size
            # A last line without its newline would glue to the next entry.
            if self._end and os.pread(self._fd, 1, self._end - 1) != b'\n':
                self._write(b'\n')
        except OSError as err:
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None

    # -- segments --------------------------------------------------------------------------
    def start_segment(self, header: JournalHeader) -> tuple[JournalHeader, str]:
        """Keep the journal as ``<journal>.<n>`` (the first free n from the header's
        segment - 1) and go on in a new file headed by `header` (its segment then n + 1).
        Return the header written and the kept file's name.

        Crash-safe: the name ``<journal>`` always holds a whole journal, the old one (which
        ends with the entry that ended it, so replaying it gives the same state) until the
        new one, written and fsynced, takes its place in one rename. The old file is
        linked to its new name first, so it is never without a name. Raises JournalError
        (then nothing changed: the journal goes on in the old file)."""
        if self._fd is None or self._write_error:
            raise JournalError(self._write_error or 'the journal is closed')
        folder = os.path.dirname(os.path.abspath(self.path))
        staged: Optional[str] = None
        descriptor = None
        archive = None
        linked = False
        try:
            for attempt in itertools.count(1):
                staged = f'{self.path}.next-{os.getpid()}-{attempt}'
                try:
                    descriptor = os.open(staged, os.O_RDWR | os.O_CREAT | os.O_EXCL
                                         | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
                    break
                except FileExistsError:
                    if attempt == 100:
                        raise
            _lock(descriptor, staged)
            number = max(1, header.segment - 1)
            while True:
                archive = f'{self.path}.{number}'
                try:
                    os.link(self.path, archive)
                    linked = True
                    break
                except FileExistsError:
                    # Linked by a planner killed before its rename: that is this file.
                    if os.path.samefile(archive, self.path):
                        break
                    number += 1
            written = replace(header, segment=number + 1)
            line = encode_header(written)
            _write_all(descriptor, line, 0)
            os.fsync(descriptor)
            os.replace(staged, self.path)
            staged = None
            _sync_folder(folder)
        except (OSError, JournalError) as err:
            if descriptor is not None:
                os.close(descriptor)
            with contextlib.suppress(OSError):
                if staged is not None:
                    os.unlink(staged)
                if linked and staged is not None:
                    os.unlink(archive)
            why = err.strerror if isinstance(err, OSError) else str(err)
            raise JournalError(f'cannot start a new segment of journal {self.path}: '
                               f'{why}') from None
        self._replace_descriptor(descriptor)
        self._end = len(line)
        return written, archive

    # -- appending -------------------------------------------------------------------------
    def _replace_descriptor(self, descriptor: int) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
        self._fd = descriptor
        self._end = 0
        self._moved = False

    def _write(self, data: bytes, sync: bool = True) -> None:
        self._end = _write_all(self._fd, data, self._end)
        if sync:
            os.fsync(self._fd)

    @property
    def end(self) -> int:
        """Offset after the last entry written."""
        return self._end

    def append(self, entry: Entry, sync: bool = True) -> None:
        """Write one entry and (unless `sync` is false: then `sync()` must follow) fsync it.
        On failure (disk full, file too large, I/O error) the file is cut back to the last
        whole entry where possible, so an entry the caller was told failed is not replayed
        later. Raises JournalError."""
        start = self._end
        try:
            self._check_writable()
            self._write(encode_entry(entry), sync)
        except OSError as err:
            self.cut_back(start)
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None

    def sync(self) -> None:
        """fsync what `append(..., sync=False)` wrote; raises JournalError."""
        try:
            self._check_writable()
            os.fsync(self._fd)
        except OSError as err:
            raise JournalError(f'cannot write journal {self.path}: {err.strerror}') from None

    def cut_back(self, offset: int) -> None:
        """Drop everything after `offset` (entries whose writing failed or that are taken
        back); best effort: a torn last line is dropped on replay anyway."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(self._fd, offset)
            os.fsync(self._fd)
        self._end = min(self._end, offset)

    def _check_writable(self) -> None:
        if self._fd is None:
            raise OSError(errno.EBADF, 'the journal is closed')

    def close(self) -> None:
        """Let go of the file and its lock."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None


def _same(one: os.stat_result, other: os.stat_result) -> bool:
    return (one.st_dev, one.st_ino) == (other.st_dev, other.st_ino)


def _lock(descriptor: int, path: str) -> None:
    """Take the journal open at `descriptor` for this process, or raise JournalLocked
    (the caller closes the descriptor)."""
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise JournalLocked(f'journal {path} is held by another planner (a planner node or '
                            '"andor simulate" has it open); two planners must never write '
                            'one journal: stop the other one, or give this one its own '
                            'journal file') from None
    except OSError as err:
        raise JournalError(f'cannot lock journal {path}: {err.strerror}') from None


def _write_all(descriptor: int, data: bytes, offset: int) -> int:
    view = memoryview(data)
    while view:
        written = os.pwrite(descriptor, view, offset)
        offset += written
        view = view[written:]
    return offset


def _sync_folder(folder: str) -> None:
    """Make a new file's directory entry durable (a journal that vanishes on power loss
    would lose everything in it)."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)
