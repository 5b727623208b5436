"""The lockstep protocol (``scan_nodes.sim.protocol``): every message kind survives its own line,
and a malformed line is refused with a ProtocolError that says what is wrong (one test per
failure mode). ROS-free: the protocol is plain text."""

from __future__ import annotations

import pytest

from scan_nodes.sim.protocol import (
    Abort,
    Close,
    Closed,
    Failed,
    Hello,
    LockstepError,
    Match,
    Matched,
    ProtocolError,
    Steps,
    StepsDone,
    decode,
    encode,
)

MESSAGES = [
    Hello("large_plant", ("/large/command",), ("/large/state",)),
    Hello("demand", (), ("/large/demand", "/small/demand")),
    Match({"/large/command": 1, "/large/state": 2}),
    Match({}),
    Matched(),
    Steps([0], [0], {"/large/command": [0]}),
    Steps([123, 124], [12_300_000, 12_400_000], {"/clock": [124, 125], "/large/state": [124, 125], "/small/state": [124, 125]}),
    Steps([0, 40, 80], [0, 4_000_000, 8_000_000], {}),
    StepsDone({"/large/state": [8]}, [800_000]),
    StepsDone({"/large/state": [8, 9]}, [800_000, 900_000]),
    StepsDone({"/large/command": [3, 4], "/large/controller/status": [3, 4]}, [None, None]),
    StepsDone({}, [None]),
    Close(12_300_000),
    Abort(0),
    Closed({"/clock": 124, "/scan/point": 4}),
    Closed({}),
    Failed("LockstepError: messages did not arrive within 5 s (/large/state: 3 of 4)"),
]


@pytest.mark.parametrize("message", MESSAGES, ids=lambda m: type(m).__name__)
def test_every_message_kind_round_trips_through_its_line(message) -> None:
    line = encode(message)
    assert line.endswith(b"\n") and line.count(b"\n") == 1
    assert decode(line[:-1]) == message
    assert decode(line[:-1].decode()) == message


def test_the_lines_are_the_documented_text() -> None:
    assert encode(Steps([3, 4], [300_000, 400_000], {"/a": [4, 5], "/b": [1, 1]})) == b"S 3:4 300000:400000 /a=4:5,/b=1:1\n"
    assert encode(StepsDone({}, [None])) == b"D - -\n"
    assert encode(StepsDone({"/a": [2, 3]}, [200, 300])) == b"D /a=2:3 200:300\n"
    assert encode(Hello("n", (), ("/x", "/y"))) == b"H n - /x,/y\n"
    assert encode(Matched()) == b"OK\n"
    assert encode(Close(5)) == b"Q 5\n" and encode(Abort(5)) == b"A 5\n"


def test_a_failure_reason_with_a_newline_stays_one_line() -> None:
    assert decode(encode(Failed("first\nsecond"))[:-1]) == Failed("first second")


def test_a_protocol_error_is_a_lockstep_error() -> None:
    assert issubclass(ProtocolError, LockstepError)


def refused(line: str | bytes, *words: str) -> None:
    with pytest.raises(ProtocolError) as info:
        decode(line)
    for word in words:
        assert word in str(info.value), (word, str(info.value))


def test_an_unknown_kind_is_refused() -> None:
    refused("X 1 2", "unknown message kind 'X'")


def test_an_empty_line_is_refused() -> None:
    refused("", "unknown message kind ''")


def test_a_missing_field_is_refused() -> None:
    refused("S 1 100000", "S (steps)", "3 field(s)")


def test_an_extra_field_is_refused() -> None:
    refused("D /a=1 200 300", "D (steps done)", "2 field(s)")


def test_a_double_space_is_refused() -> None:
    refused("S 1  100000 -", "single spaces")


def test_a_non_integer_step_index_is_refused() -> None:
    refused("S 1:one 100000:200000 -", "S step indices", "'one'")


def test_an_empty_entry_in_a_list_is_refused() -> None:
    refused("S 1::2 100000:200000:300000 -", "S step indices", "''")


def test_steps_with_fewer_times_than_indices_are_refused() -> None:
    refused("S 1:2 100000 -", "S times (ns)", "1 time(s) for 2 step(s)")


def test_a_counts_list_of_another_length_is_refused() -> None:
    refused("S 1:2 100000:200000 /a=1", "S expected counts of /a", "1 count(s) for 2 step(s)")


def test_answers_with_a_counts_list_of_another_length_are_refused() -> None:
    refused("D /a=1:2:3 100:200", "D published counts of /a", "3 count(s) for 2 step(s)")


def test_a_topic_with_a_colon_is_refused() -> None:
    refused("H node /a:b -", "H subscribed topics", "colon")


def test_a_negative_time_is_refused() -> None:
    refused("Q -5", "Q time (ns)", "'-5'")


def test_a_count_without_equals_is_refused() -> None:
    refused("S 1 100000 /a", "S expected counts", "topic=count", "'/a'")


def test_a_signed_count_is_refused() -> None:
    refused("S 1 100000 /a=+1", "S expected counts of /a", "'+1'")


def test_a_non_integer_count_is_refused() -> None:
    refused("B /clock=many", "B received counts of /clock", "'many'")


def test_a_topic_given_twice_is_refused() -> None:
    refused("R /a=1,/a=2", "R counts", "/a given twice")


def test_a_topic_given_twice_in_a_step_is_refused() -> None:
    refused("S 1 100000 /a=1,/a=1", "S expected counts", "/a given twice")


def test_an_empty_topic_name_is_refused() -> None:
    refused("D =3 -", "D published counts", "topic name ''")


def test_an_empty_topic_in_a_list_is_refused() -> None:
    refused("H node /a,,/b -", "H subscribed topics", "topic name ''")


def test_a_bad_next_due_is_refused() -> None:
    refused("D /a=1:2 200:soon", "D next due (ns)", "'soon'")


def test_ok_with_a_field_is_refused() -> None:
    refused("OK 1", "OK message takes no field")


def test_a_failure_without_reason_is_refused() -> None:
    refused("E", "E (failed) message needs a reason")


def test_a_line_with_a_newline_inside_is_refused() -> None:
    refused("Q 5\nQ 6", "newline inside")


def test_a_line_that_is_not_ascii_is_refused() -> None:
    refused("Q 5\u00e9".encode(), "not ASCII")


def test_a_non_ascii_digit_is_refused() -> None:
    refused("Q \u0665", "Q time (ns)")


def test_encoding_something_else_is_a_type_error() -> None:
    with pytest.raises(ProtocolError, match="not a lockstep message"):
        encode("S 1 2 -")  # type: ignore[arg-type]  # the point of the test


def _channel_pair():
    import socket

    from scan_nodes.sim.protocol import LineChannel

    ours, theirs = socket.socketpair()
    return LineChannel(ours, wait_for_input=True), theirs


def test_an_abort_split_between_two_reads_is_seen() -> None:
    channel, peer = _channel_pair()
    peer.sendall(b"S 1 100000 -\nA")
    assert not channel.abort_requested()
    peer.sendall(b" 5\n")
    assert channel.abort_requested()
    assert channel.recv() == Steps([1], [100000], {}) and channel.recv() == Abort(5)


def test_an_abort_as_the_first_line_is_seen() -> None:
    channel, peer = _channel_pair()
    peer.sendall(b"A 0\n")
    assert channel.abort_requested()


def test_a_close_is_not_an_abort() -> None:
    channel, peer = _channel_pair()
    peer.sendall(b"Q 5\n")
    assert not channel.abort_requested()
    assert channel.recv() == Close(5)


def test_a_peer_gone_counts_as_an_abort() -> None:
    channel, peer = _channel_pair()
    peer.close()
    assert channel.abort_requested()
