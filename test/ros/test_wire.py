"""The report topics' wire format, read and written without a node: what `report_payload`
makes of the bytes a subscription hands the node, and the reasons it refuses with."""
from __future__ import annotations

import struct

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from andor_planner.core.problems import ReportFormatError
from andor_planner.core.reports import MAX_REPORT_BYTES
from andor_planner.ros.wire import message_excerpt, report_payload, serialized_string


@pytest.mark.parametrize('data', [b'', b'Leg1_T', '{"name": "h2", "graph": "T\u00e4"}'.encode(),
                                  b'\xff\xfe not UTF-8', b'a' * MAX_REPORT_BYTES])
def test_what_is_written_reads_back_unchanged(data):
    assert report_payload(serialized_string(data)) == data


def test_rclpy_serialized_strings_read_as_rclpy_wrote_them():
    text = '[{"name": "Plate_initialPose"}, "Leg1_T", "f\u00fc\u00dfe"]'
    serialized = serialize_message(String(data=text))
    assert serialized == serialized_string(text.encode())    # the same bytes both ways
    assert report_payload(serialized) == text.encode()


def test_big_endian_cdr_is_read_too():
    data = b'Leg1_T'
    serialized = b'\x00\x00\x00\x00' + struct.pack('>I', len(data) + 1) + data + b'\x00'
    assert report_payload(serialized) == data


@pytest.mark.parametrize('serialized, reason', [
    (serialized_string(b'a' * (MAX_REPORT_BYTES + 1)),
     f'report of {MAX_REPORT_BYTES + 1} bytes is above the limit of {MAX_REPORT_BYTES} bytes'),
    (b'\x07\x07', 'cannot decode the message: not a serialized std_msgs/String'),
    (b'\x00\x01\x00\x00\xff\xff\xff\x7fLeg1_T\x00', 'truncated message'),
    (b'\x00\x01\x00\x00\x03\x00', 'truncated message'),
    (b'\x00\x01\x00\x00\x00\x00\x00\x00', 'truncated message'),         # length 0: no NUL
    (serialized_string(b'Leg1_T')[:-1], 'truncated message'),
])
def test_unreadable_messages_are_refused_with_the_reason(serialized, reason):
    with pytest.raises(ReportFormatError) as raised:
        report_payload(serialized)
    assert str(raised.value) == reason


def test_the_excerpt_names_a_message_by_the_start_of_its_text():
    assert message_excerpt(serialized_string(b'  Leg1_T ')) == 'Leg1_T'
    long = message_excerpt(serialized_string(b'x' * 1000))
    assert long == 'x' * 57 + '...'
    assert message_excerpt(b'\x07\x07') == ''
    assert message_excerpt(serialized_string(b'\xff' * 3)) == '\ufffd' * 3
