"""The journal: every accepted report, undo, reset and graph switch, one JSON line each.

Three rooms, one concept each, all named here for the callers:

* `journal_codec`: the format, both directions (typed header and entries, their JSON lines,
  which entry type has which ``op`` and fields);
* `journal_replay`: reading a journal back (`JournalContents`, the one compatibility check
  `JournalContents.mismatch`) and replaying it on a planner;
* `journal_file`: the file on disk (locked for one planner, appended to, started anew as a
  new segment at a reset or switch, moved aside).

An accepted reset or switch ends the segment: its entry is the segment's last line, the file
is kept as ``<journal>.<n>`` and a new segment with its own header takes the journal's name,
so a start-up replays only the run since the last reset. Version 1 journals (no agents, no
segments) are read, and appended to as they are.
"""
from .journal_codec import (agents_difference, AvailabilityEntry, decode_entry, decode_header,
                            encode_entry, encode_header, Entry, FailureEntry, GraphEntry,
                            GraphRef, JournalDamaged, JournalHeader, KNOWN_VERSIONS,
                            PlannerOptions, ReportEntry, ResetEntry, SCHEMA_JOURNAL,
                            SCHEMA_PREFIX, UndoEntry, UnreadableEntry, VERSION)
from .journal_file import JournalFile, JournalLocked, move_aside
from .journal_replay import (JournalContents, MAX_JOURNAL_BYTES, MAX_LINE_BYTES,
                             parse_journal, read_journal, replay)

__all__ = [
    'agents_difference', 'AvailabilityEntry', 'decode_entry', 'decode_header', 'encode_entry',
    'encode_header', 'Entry', 'FailureEntry', 'GraphEntry', 'GraphRef', 'JournalContents',
    'JournalDamaged', 'JournalFile', 'JournalHeader', 'JournalLocked', 'KNOWN_VERSIONS',
    'MAX_JOURNAL_BYTES', 'MAX_LINE_BYTES', 'move_aside', 'parse_journal', 'PlannerOptions',
    'read_journal', 'replay', 'ReportEntry', 'ResetEntry', 'SCHEMA_JOURNAL', 'SCHEMA_PREFIX',
    'UndoEntry', 'UnreadableEntry', 'VERSION',
]
