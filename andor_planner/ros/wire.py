"""The report topics' wire format: a serialized std_msgs/String, read without rclpy's decoder.

The node takes its report subscriptions raw, so the size limit applies to the bytes before
anything is decoded, and invalid UTF-8 reaches the report parser as it came (rclpy would
replace it). `report_payload` reads such a message; `serialized_string` writes one (for
clients and tests that publish chosen bytes); `message_excerpt` names one that could not be
read, in an event.
"""
from __future__ import annotations

import struct

from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from ..core.outcomes import excerpt
from ..core.problems import ReportFormatError
from ..core.reports import MAX_REPORT_BYTES

#: Encapsulation identifiers of plain CDR (XCDR1 and XCDR2, big and little endian): a
#: serialized std_msgs/String is then the identifier, two option bytes, a uint32 length
#: that counts the terminating NUL, and the bytes.
_PLAIN_CDR = {b'\x00\x00': '>', b'\x00\x01': '<', b'\x00\x06': '>', b'\x00\x07': '<'}
#: Plain CDR, little endian (what Fast DDS writes on x86 and ARM).
_CDR_LITTLE_ENDIAN = b'\x00\x01\x00\x00'
#: Serialization overhead of a std_msgs/String: header, length and terminating NUL.
STRING_OVERHEAD = 9
#: Characters of a message's text an event shows when the message could not be read.
EXCERPT_CHARACTERS = 60


def report_payload(serialized: bytes) -> bytes:
    """The bytes a serialized std_msgs/String carries, unread.

    Raises ReportFormatError for a message above the size limit (checked first, on the
    serialized length), a truncated one, or one that is no serialized String at all.
    """
    if len(serialized) > MAX_REPORT_BYTES + STRING_OVERHEAD:
        raise ReportFormatError(f'report of {len(serialized) - STRING_OVERHEAD} bytes is '
                                f'above the limit of {MAX_REPORT_BYTES} bytes')
    endian = _PLAIN_CDR.get(bytes(serialized[:2]))
    if endian is None:
        # Another encapsulation: let rclpy decode it (it replaces invalid UTF-8).
        try:
            return deserialize_message(serialized, String).data.encode('utf-8')
        except Exception:  # noqa: B902 - whatever the decoder raises, it is junk
            raise ReportFormatError('cannot decode the message: not a serialized '
                                    'std_msgs/String') from None
    if len(serialized) < 8:
        raise ReportFormatError('truncated message')
    (length,) = struct.unpack(endian + 'I', serialized[4:8])
    data = serialized[8:8 + length]
    if length < 1 or len(data) != length or data[-1:] != b'\x00':
        raise ReportFormatError('truncated message')
    return bytes(data[:-1])


def serialized_string(data: bytes) -> bytes:
    """A std_msgs/String carrying `data`, serialized as Fast DDS does (plain CDR, little
    endian): `report_payload(serialized_string(b))` is `b`."""
    return _CDR_LITTLE_ENDIAN + struct.pack('<I', len(data) + 1) + data + b'\x00'


def message_excerpt(serialized: bytes) -> str:
    """The start of a serialized message's text, to name a report that could not be read
    (or was not read: a refusal under overload decodes nothing)."""
    text = bytes(serialized[8:8 + EXCERPT_CHARACTERS + 1]).rstrip(b'\x00')
    return excerpt(text.decode('utf-8', 'replace'), EXCERPT_CHARACTERS)
