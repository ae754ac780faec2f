"""The frame stream over real ZeroMQ on loopback: delivery, counters, bad input, the end.

Every blocking call has a timeout, so a broken stream fails a test instead of hanging it.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zmq

from avdm_common.errors import FrameError
from avdm_common.framestream import (
    HEADER,
    MAGIC,
    VERSION,
    EndOfStream,
    FramePublisher,
    FrameSubscriber,
    StreamFrame,
    from_msg,
    to_msg,
)
from avdm_uav.camera_sources import EndOfSource, MalformedFrame, SourceFrame, StreamSource

ROWS, COLS = 66, 60
WAIT_S = 5.0  # the longest any single step may take before the test fails
RNG = np.random.default_rng(11)


def _frame(seq: int) -> np.ndarray:
    """A frame whose pixels identify its seq."""
    return ((np.arange(ROWS * COLS, dtype=np.int64).reshape(ROWS, COLS) + 7 * seq) % 256).astype(np.uint8)


@pytest.fixture
def pub() -> Iterator[FramePublisher]:
    with FramePublisher("tcp://127.0.0.1:0") as p:
        yield p


@pytest.fixture
def sub(pub: FramePublisher) -> Iterator[FrameSubscriber]:
    with FrameSubscriber(pub.address, connect_timeout_s=WAIT_S) as s:
        assert pub.wait_for_subscribers(1, timeout_s=WAIT_S)
        yield s


@pytest.fixture
def raw_pub() -> Iterator[tuple[zmq.Socket, str]]:
    """A plain XPUB socket of our own, to send what FramePublisher never would."""
    ctx = zmq.Context()
    sock = ctx.socket(zmq.XPUB)
    sock.setsockopt(zmq.LINGER, 0)
    sock.bind("tcp://127.0.0.1:*")
    try:
        yield sock, sock.getsockopt_string(zmq.LAST_ENDPOINT)
    finally:
        sock.close()
        ctx.term()


def _subscribed(raw: zmq.Socket) -> None:
    assert raw.poll(int(WAIT_S * 1000), zmq.POLLIN), "the subscriber never subscribed"
    assert raw.recv()[:1] == b"\x01"


def test_that_the_header_is_the_documented_26_byte_little_endian_layout() -> None:
    header, pixels = to_msg(258, 1.5, np.zeros((3, 2), np.uint8))
    assert HEADER.format == "<4sBBHHQd" and len(header) == 26
    assert header[:4] == b"AVDF" and header[4] == 1 and header[5] == 1
    assert header[6:8] == (3).to_bytes(2, "little") and header[8:10] == (2).to_bytes(2, "little")
    assert header[10:18] == (258).to_bytes(8, "little")
    assert pixels == bytes(6)


def test_that_a_message_decodes_to_the_frame_that_was_encoded() -> None:
    frame = RNG.integers(0, 256, (ROWS, COLS), dtype=np.uint8)
    got = from_msg(to_msg(3, 0.125, frame[:, ::-1]))  # a non-contiguous view is sent as its pixels
    assert isinstance(got, StreamFrame)
    assert got.seq == 3 and got.t_s == 0.125 and np.array_equal(got.frame, frame[:, ::-1])


@pytest.mark.parametrize(
    "bad",
    [np.zeros((4, 4), np.float32), np.zeros((4, 4, 3), np.uint8), np.zeros(16, np.uint8), np.zeros((0, 4), np.uint8), [[1, 2]]],
    ids=["float32", "colour", "1-D", "empty", "a list"],
)
def test_that_publishing_anything_but_a_2d_uint8_frame_raises_a_frame_error(pub: FramePublisher, bad: object) -> None:
    with pytest.raises(FrameError, match=r"2-D uint8|rows and columns"):
        pub.publish(0, 0.0, bad)  # type: ignore[arg-type]
    assert pub.published == 0


def test_that_a_published_frame_arrives_with_its_exact_bytes_seq_and_time(pub: FramePublisher, sub: FrameSubscriber) -> None:
    frame = RNG.integers(0, 256, (ROWS, COLS), dtype=np.uint8)
    sent = frame.copy()
    pub.publish(41, 12.345678901234, frame)
    frame[:] = 0  # the publisher copied it: changing it afterwards changes nothing sent
    got = sub.receive(timeout_s=WAIT_S)
    assert got is not None
    assert got.seq == 41 and got.t_s == 12.345678901234
    assert got.frame.dtype == np.uint8 and got.frame.shape == (ROWS, COLS)
    assert got.frame.tobytes() == sent.tobytes()
    got.frame[0, 0] ^= 0xFF  # the caller owns a writable copy
    assert (sub.received, sub.malformed, sub.missing, sub.last_seq) == (1, 0, 0, 41)


def test_that_receive_returns_none_when_nothing_arrives_within_the_timeout(sub: FrameSubscriber) -> None:
    t0 = time.monotonic()
    assert sub.receive(timeout_s=0.1) is None
    assert 0.09 <= time.monotonic() - t0 < 1.0


def test_that_two_seconds_at_200_frames_per_second_of_66_by_60_lose_no_frame(pub: FramePublisher, sub: FrameSubscriber) -> None:
    n, rate_hz = 400, 200.0
    frames = [_frame(i) for i in range(n)]

    def publish_paced() -> None:
        t0 = time.perf_counter()
        for i in range(n):
            while time.perf_counter() < t0 + i / rate_hz:
                time.sleep(0.0002)
            pub.publish(i, time.perf_counter(), frames[i])  # t_s: the send time, to measure latency
        pub.close()

    sender = threading.Thread(target=publish_paced, daemon=True)
    sender.start()
    got: list[StreamFrame] = []
    latency_s: list[float] = []
    with pytest.raises(EndOfStream):
        while len(got) <= n:  # the end marker ends this loop
            msg = sub.receive(timeout_s=WAIT_S)
            assert msg is not None, f"timed out after {len(got)} frames"
            latency_s.append(time.perf_counter() - msg.t_s)
            got.append(msg)
    sender.join(timeout=WAIT_S)
    assert not sender.is_alive()
    assert [m.seq for m in got] == list(range(n))
    assert all(np.array_equal(m.frame, frames[m.seq]) for m in got)
    assert (sub.received, sub.missing, sub.malformed, sub.out_of_order) == (n, 0, 0, 0)
    lat_ms = 1000.0 * np.array(latency_s)
    print(
        f"latency over loopback: median {np.median(lat_ms):.2f} ms, p99 {np.percentile(lat_ms, 99):.2f} ms, max {lat_ms.max():.2f} ms"
    )
    assert lat_ms.max() < 1000.0  # every frame within a second, even on a loaded machine


def test_that_a_gap_in_seq_is_counted_in_missing(pub: FramePublisher, sub: FrameSubscriber) -> None:
    for seq in (0, 1, 2, 5, 6, 10):
        pub.publish(seq, seq / 200, _frame(seq))
    seqs = []
    for _ in range(6):
        got = sub.receive(timeout_s=WAIT_S)
        assert got is not None
        seqs.append(got.seq)
    assert seqs == [0, 1, 2, 5, 6, 10]
    assert sub.missing == 2 + 3 and sub.received == 6 and sub.last_seq == 10


def test_that_frames_lost_before_the_end_marker_are_counted_in_missing(raw_pub: tuple[zmq.Socket, str]) -> None:
    raw, address = raw_pub
    with FrameSubscriber(address) as sub:
        _subscribed(raw)
        raw.send_multipart(to_msg(0, 0.0, _frame(0)))
        raw.send_multipart([HEADER.pack(MAGIC, VERSION, 0, 0, 0, 4, 0.02), b""])  # the end after seq 4
        assert sub.receive(timeout_s=WAIT_S) is not None
        with pytest.raises(EndOfStream) as end:
            sub.receive(timeout_s=WAIT_S)
        assert end.value.last_seq == 4 and sub.missing == 4


def test_that_malformed_messages_are_counted_and_skipped_while_later_frames_still_arrive(
    raw_pub: tuple[zmq.Socket, str],
) -> None:
    raw, address = raw_pub
    good_header, good_pixels = to_msg(9, 0.5, _frame(9))
    malformed = [
        [b"hello"],  # one part
        [good_header, good_pixels, b"extra"],  # three parts
        [good_header[:-1], good_pixels],  # a short header
        [b"XXXX" + good_header[4:], good_pixels],  # wrong magic
        [good_header[:4] + b"\x02" + good_header[5:], good_pixels],  # wrong version
        [good_header[:5] + b"\x07" + good_header[6:], good_pixels],  # unknown dtype
        [good_header, good_pixels[:-1]],  # one pixel short of rows * cols
        [HEADER.pack(MAGIC, VERSION, 1, 0, COLS, 9, 0.5), b""],  # zero rows
        [HEADER.pack(MAGIC, VERSION, 0, 1, 1, 9, 0.5), b"\x00"],  # an end marker with pixels
        [RNG.bytes(26), RNG.bytes(100)],
    ]
    with FrameSubscriber(address) as sub:
        _subscribed(raw)
        for parts in malformed:
            raw.send_multipart(parts)
        raw.send_multipart([good_header, good_pixels])
        got = sub.receive(timeout_s=WAIT_S)
        assert got is not None and got.seq == 9 and np.array_equal(got.frame, _frame(9))
        assert sub.malformed == len(malformed) and sub.received == 1
        assert sub.receive(timeout_s=0.05) is None  # still working, nothing else queued


def test_that_garbage_bytes_on_the_publishers_tcp_port_leave_it_publishing(pub: FramePublisher, sub: FrameSubscriber) -> None:
    host, port = pub.address.removeprefix("tcp://").rsplit(":", 1)
    zmtp_like = b"\xff" + bytes(8) + b"\x7f" + b"\x03\x00NULL" + RNG.bytes(300)  # a greeting, then nonsense
    idle = socket.create_connection((host, int(port)), timeout=WAIT_S)  # connects and never speaks
    try:
        for payload in (RNG.bytes(64 * 1024), zmtp_like, b"GET / HTTP/1.1\r\nHost: x\r\n\r\n", b"\x00" * 10):
            with socket.create_connection((host, int(port)), timeout=WAIT_S) as raw:
                raw.sendall(payload)
                raw.settimeout(0.3)
                try:
                    while raw.recv(4096):  # ZeroMQ rejects the peer and closes the connection
                        pass
                except (ConnectionResetError, TimeoutError):
                    pass
        # Random bytes can pass for a legacy ZMTP 1.0 subscription, so pub.subscriptions may
        # count them: wait for the new subscriber by publishing until it has a frame.
        with FrameSubscriber(pub.address, connect_timeout_s=WAIT_S) as late:
            deadline, seq, got_late = time.monotonic() + WAIT_S, 0, None
            while got_late is None and time.monotonic() < deadline:
                pub.publish(seq, seq / 200, _frame(seq))
                seq += 1
                got_late = late.receive(timeout_s=0.01)
            assert got_late is not None and np.array_equal(got_late.frame, _frame(got_late.seq))
            got = [sub.receive(timeout_s=WAIT_S) for _ in range(seq)]
            assert [g.seq for g in got if g is not None] == list(range(seq))
            assert all(np.array_equal(g.frame, _frame(g.seq)) for g in got if g is not None)
            assert (sub.missing, sub.malformed, late.malformed) == (0, 0, 0)
    finally:
        idle.close()


def test_that_closing_the_publisher_raises_end_of_stream_in_the_subscriber_every_time(
    pub: FramePublisher, sub: FrameSubscriber
) -> None:
    pub.publish(3, 0.25, _frame(3))
    pub.close()
    assert sub.receive(timeout_s=WAIT_S) is not None  # frames sent before the end are delivered
    for _ in range(2):
        with pytest.raises(EndOfStream) as end:
            sub.receive(timeout_s=WAIT_S)
        assert end.value.last_seq == 3 and end.value.t_s == 0.25
    assert sub.missing == 0
    with pytest.raises(RuntimeError, match="closed"):
        pub.publish(4, 0.3, _frame(4))


def test_that_a_stream_source_gives_source_frames_and_then_end_of_source(pub: FramePublisher) -> None:
    with StreamSource(pub.address, connect_timeout_s=WAIT_S) as source:
        assert pub.wait_for_subscribers(1, timeout_s=WAIT_S)
        assert source.shape is None and source.description.endswith(pub.address)
        pub.publish(100, 0.5, _frame(0))
        pub.publish(101, 0.505, np.zeros((10, 10), np.uint8))  # another shape: reported once, skipped
        pub.publish(102, 0.51, _frame(2))
        pub.close()
        first = source.read(timeout_s=WAIT_S)
        with pytest.raises(MalformedFrame, match=r"frame seq 101 is 10 x 10 pixels, the camera's are 66 x 60"):
            source.read(timeout_s=WAIT_S)
        got = [first, source.read(timeout_s=WAIT_S)]
        assert got == [
            SourceFrame(got[0].frame, 0.5, 0, 100),  # type: ignore[union-attr]
            SourceFrame(got[1].frame, 0.51, 1, 102),  # type: ignore[union-attr]
        ]
        assert np.array_equal(got[1].frame, _frame(2))  # type: ignore[union-attr]
        assert source.shape == (ROWS, COLS) and source.wrong_shape == 1 and source.malformed == 1
        with pytest.raises(EndOfSource):
            source.read(timeout_s=WAIT_S)
        with pytest.raises(EndOfSource):
            source.read(timeout_s=WAIT_S)


def test_that_a_first_stream_frame_of_the_wrong_size_is_a_malformed_frame_when_the_camera_shape_is_known(
    pub: FramePublisher,
) -> None:
    with StreamSource(pub.address, connect_timeout_s=WAIT_S, shape=(ROWS, COLS)) as source:
        assert pub.wait_for_subscribers(1, timeout_s=WAIT_S)
        pub.publish(1, 0.5, np.zeros((ROWS + 1, COLS), np.uint8))  # the first frame is the odd one
        pub.publish(2, 0.505, _frame(2))
        with pytest.raises(MalformedFrame, match=rf"seq 1 is {ROWS + 1} x {COLS} pixels, the camera's are {ROWS} x {COLS}"):
            source.read(timeout_s=WAIT_S)
        got = source.read(timeout_s=WAIT_S)  # the stream goes on with the right frames
        assert got is not None and got.seq == 2 and got.index == 0 and np.array_equal(got.frame, _frame(2))
        assert (source.shape, source.wrong_shape, source.malformed) == ((ROWS, COLS), 1, 1)


def test_that_a_malformed_message_in_a_stream_source_is_reported_once_and_the_stream_goes_on(
    raw_pub: tuple[zmq.Socket, str],
) -> None:
    raw, address = raw_pub
    good_header, good_pixels = to_msg(9, 0.5, _frame(9))
    with StreamSource(address, shape=(ROWS, COLS)) as source:
        _subscribed(raw)
        raw.send_multipart([good_header[:5] + b"\x07" + good_header[6:], good_pixels])  # a 16-bit (unknown) dtype
        raw.send_multipart([good_header, good_pixels[:-1]])
        raw.send_multipart([good_header, good_pixels])
        with pytest.raises(MalformedFrame, match=r"seq 9: pixel type 7, not 1 \(uint8 grey\)"):
            source.read(timeout_s=WAIT_S)
        with pytest.raises(MalformedFrame, match=rf"seq 9: {ROWS * COLS - 1} pixel bytes for {ROWS} x {COLS} pixels"):
            source.read(timeout_s=WAIT_S)
        got = source.read(timeout_s=WAIT_S)
        assert got is not None and got.seq == 9
        assert source.malformed == 2 and source.subscriber.malformed == 2 and source.wrong_shape == 0


@pytest.mark.parametrize("address", ["tcp://0.0.0.0:0", "tcp://*:5600", "tcp://192.168.1.10:5600", "tcp://eth0:5600"])
def test_that_binding_to_a_non_loopback_address_is_refused_without_allow_remote(address: str) -> None:
    with pytest.raises(ValueError, match=r"not a loopback address.*allow_remote=True"):
        FramePublisher(address)


def test_that_allow_remote_binds_all_interfaces_and_reports_the_real_port() -> None:
    with FramePublisher("tcp://0.0.0.0:0", allow_remote=True) as p:
        host, port = p.address.removeprefix("tcp://").rsplit(":", 1)
        assert host == "0.0.0.0" and 0 < int(port) < 65536


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:*", "tcp://localhost:0", "tcp://127.0.0.2:0"])
def test_that_a_random_port_on_loopback_is_bound_and_reported(address: str) -> None:
    with FramePublisher(address) as p:
        port = p.address.rsplit(":", 1)[1]
        assert port.isdigit() and int(port) > 0


@pytest.mark.parametrize(
    "address", ["udp://127.0.0.1:5600", "inproc://frames", "127.0.0.1:5600", "tcp://127.0.0.1", "tcp://127.0.0.1:http"]
)
def test_that_an_address_that_is_not_tcp_or_ipc_is_refused(address: str) -> None:
    with pytest.raises(ValueError, match="tcp://HOST:PORT"):
        FramePublisher(address)


def test_that_frames_also_travel_over_an_ipc_socket(tmp_path: Path) -> None:
    with FramePublisher(f"ipc://{tmp_path}/frames") as pub, FrameSubscriber(pub.address, connect_timeout_s=WAIT_S) as sub:
        assert pub.address == f"ipc://{tmp_path}/frames"
        assert pub.wait_for_subscribers(1, timeout_s=WAIT_S)
        pub.publish(5, 0.025, _frame(5))
        got = sub.receive(timeout_s=WAIT_S)
        assert got is not None and got.seq == 5 and np.array_equal(got.frame, _frame(5))


def test_that_binding_a_port_already_in_use_is_a_clear_os_error(pub: FramePublisher) -> None:
    with pytest.raises(OSError, match="cannot bind"):
        FramePublisher(pub.address)


def test_that_a_subscriber_waiting_for_an_absent_publisher_times_out() -> None:
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match=f"127.0.0.1:{port}"):
        FrameSubscriber(f"tcp://127.0.0.1:{port}", connect_timeout_s=0.3)
    assert time.monotonic() - t0 < 2.0


def test_that_a_subscriber_started_before_the_publisher_receives_its_frames() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    with FrameSubscriber(address) as sub, FramePublisher(address) as pub:
        assert pub.wait_for_subscribers(1, timeout_s=WAIT_S)
        pub.publish(0, 0.0, _frame(0))
        got = sub.receive(timeout_s=WAIT_S)
        assert got is not None and np.array_equal(got.frame, _frame(0))
