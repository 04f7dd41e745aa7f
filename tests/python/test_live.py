"""markerfill.Producer and markerfill.Subscriber over real loopback ZeroMQ sockets: against
plain pyzmq peers, and end to end through markerfilld (when MARKERFILL_DAEMON is set)."""

import json
import os
import re
import subprocess
import time

import numpy as np
import pytest

import markerfill
from markerfill import wire

zmq = pytest.importorskip("zmq")  # python3-zmq is in scripts/install-deps; ctest requires it


def bound(socket_type):
    socket = zmq.Context.instance().socket(socket_type)
    socket.setsockopt(zmq.LINGER, 0)
    socket.bind("tcp://127.0.0.1:*")
    return socket, socket.getsockopt_string(zmq.LAST_ENDPOINT)


def receive(socket, timeout_ms=5000):
    assert socket.poll(timeout_ms, zmq.POLLIN), "nothing arrived"
    return socket.recv()


def test_producer_sends_metadata_frames_and_end_of_stream():
    pull, endpoint = bound(zmq.PULL)
    labels = ["A", "B", "C"]
    frames = np.arange(2 * 3 * 3, dtype=np.float64).reshape(2, 3, 3) / 100.0  # metres
    frames[1, 2, 0] = np.nan
    with markerfill.Producer(endpoint, "walk", labels, rate=100.0, units="m") as producer:
        for t, frame in enumerate(frames):
            producer.send(frame, source_frame=10 + t, capture_time_ns=1000 + t)
    meta = wire.decode(receive(pull))
    assert isinstance(meta, wire.Metadata)
    assert meta.marker_names == labels and meta.rate_hz == 100.0 and meta.units == "mm"
    for t in range(2):
        frame = wire.decode(receive(pull))
        assert isinstance(frame, wire.Frame) and not frame.smoothed
        assert (frame.sequence, frame.source_frame, frame.capture_time_ns) == (t, 10 + t, 1000 + t)
        expected = frames[t] * 1000.0
        if t == 1:  # a marker with any NaN coordinate goes out missing, all NaN
            expected[2, :] = np.nan
        np.testing.assert_array_equal(frame.positions_mm, expected)
        states = [wire.MarkerState.OBSERVED] * 3
        if t == 1:
            states[2] = wire.MarkerState.MISSING
        assert list(frame.states) == states
    end = wire.decode(receive(pull))
    assert isinstance(end, wire.EndOfStream)
    assert (end.frame_count, end.last_source_frame) == (2, 11)
    pull.close()


def test_producer_rejects_bad_input():
    with pytest.raises(ValueError, match="stream name"):
        markerfill.Producer("tcp://127.0.0.1:1", "bad/name", ["A"], rate=10.0)
    with pytest.raises(markerfill.Error, match="unknown length unit"):
        markerfill.Producer("tcp://127.0.0.1:1", "ok", ["A"], rate=10.0, units="furlong")


def test_subscriber_yields_frames_with_labels_until_end_of_stream():
    pub, endpoint = bound(zmq.PUB)
    subscriber = markerfill.Subscriber(endpoint, "walk", kinds=("live",), timeout_ms=5000)
    meta = markerfill._core.encode_metadata("walk", 1, ["A", "B"], 50.0, "test")
    frame = markerfill._core.encode_frame("walk", 0, 1, 5, 1, np.array([[1.0, 2, 3], [4, 5, 6]]))
    other = markerfill._core.encode_frame("walkfast", 0, 1, 5, 1, np.zeros((2, 3)))
    end = markerfill._core.encode_end_of_stream("walk", 1, 1)
    # Slow joiner: publish metadata until the subscription has reached the publisher.
    deadline = time.monotonic() + 10
    while subscriber.metadata is None and time.monotonic() < deadline:
        pub.send_multipart([b"walk/meta", meta])
        subscriber.receive(timeout_ms=50)
    assert subscriber.labels == ["A", "B"]
    pub.send_multipart([b"walkfast/live", other])  # another stream: not subscribed
    pub.send_multipart([b"walk/smoothed", frame])  # topic disagrees with the payload: skipped
    pub.send_multipart([b"walk/live", frame])
    pub.send_multipart([b"walk/eos", end])
    got = list(subscriber)
    assert len(got) == 1 and isinstance(got[0], wire.Frame)
    np.testing.assert_array_equal(got[0].positions_mm, [[1, 2, 3], [4, 5, 6]])
    assert subscriber.end is not None and subscriber.end.frame_count == 1
    subscriber.close()
    pub.close()


def test_subscriber_counts_sequence_gaps_and_a_session_change_as_losses():
    pub, endpoint = bound(zmq.PUB)
    subscriber = markerfill.Subscriber(endpoint, "walk", kinds=("live",), timeout_ms=5000)
    meta = markerfill._core.encode_metadata("walk", 1, ["A"], 50.0, "test")
    deadline = time.monotonic() + 10
    while subscriber.metadata is None and time.monotonic() < deadline:
        pub.send_multipart([b"walk/meta", meta])
        subscriber.receive(timeout_ms=50)

    def frame(session, sequence, source):
        data = bytearray(markerfill._core.encode_frame("walk", sequence, source, 5, 1,
                                                       np.zeros((1, 3))))
        offset = wire.body_offset_for(len("walk"))  # session_id leads the frame body
        data[offset:offset + 8] = session.to_bytes(8, "little")
        return bytes(data)

    # Session 7: 0..4 with 2 missing; session 9 (a restart) starts at 0, the producer 4 ahead.
    for sequence, source in [(0, 1), (1, 2), (3, 4), (4, 5)]:
        pub.send_multipart([b"walk/live", frame(7, sequence, source)])
    for sequence, source in [(0, 10), (1, 11)]:
        pub.send_multipart([b"walk/live", frame(9, sequence, source)])
    pub.send_multipart([b"walk/eos", markerfill._core.encode_end_of_stream("walk", 2, 11)])
    got = list(subscriber)
    assert [(f.session_id, f.sequence) for f in got] == [(7, 0), (7, 1), (7, 3), (7, 4), (9, 0),
                                                          (9, 1)]
    assert subscriber.session_changed
    change, = subscriber.session_changes
    assert (change.from_session, change.to_session, change.first_sequence) == (7, 9, 0)
    assert (change.last_source_frame, change.first_source_frame, change.lost) == (5, 10, 4)
    assert subscriber.frames_lost == 1 + 4
    subscriber.close()
    pub.close()


def wait_joined(pub, subscriber, stream="walk"):
    meta = markerfill._core.encode_metadata(stream, 1, ["A", "B", "C", "D"], 50.0, "test")
    deadline = time.monotonic() + 10
    while subscriber.metadata is None and time.monotonic() < deadline:
        pub.send_multipart([f"{stream}/meta".encode(), meta])
        subscriber.receive(timeout_ms=50)
    assert subscriber.metadata is not None


def test_subscriber_frames_carry_the_state_values_of_fill():
    pub, endpoint = bound(zmq.PUB)
    subscriber = markerfill.Subscriber(endpoint, "walk", kinds=("live",), timeout_ms=5000)
    assert subscriber._input._socket.getsockopt(zmq.RCVHWM) == 0  # protocol/README.md, delivery policy
    wait_joined(pub, subscriber)
    wire_states = [wire.MarkerState.OBSERVED, wire.MarkerState.FILLED_LIVE,
                   wire.MarkerState.MISSING, wire.MarkerState.UNFILLABLE]
    positions = np.array([[1.0, 2, 3], [4, 5, 6], [np.nan] * 3, [np.nan] * 3])
    data = markerfill._core.encode_frame("walk", 0, 1, 5, 1, positions, states=wire_states)
    assert list(wire.decode(data).states) == wire_states  # the wire keeps its own values
    pub.send_multipart([b"walk/live", data])
    pub.send_multipart([b"walk/eos", markerfill._core.encode_end_of_stream("walk", 1, 1)])
    got = list(subscriber)
    assert len(got) == 1
    states = got[0].states
    assert list(states) == [markerfill.State.OBSERVED, markerfill.State.FILLED,
                            markerfill.State.MISSING, markerfill.State.UNFILLABLE]
    assert (states == markerfill.State.FILLED).sum() == 1  # not the observed sample
    assert list(got[0].wire_states) == wire_states
    assert subscriber.ended_by == "eos"
    subscriber.close()
    pub.close()


def test_subscriber_counts_a_late_join_apart_from_losses():
    def run(first, ended_at=None):
        pub, endpoint = bound(zmq.PUB)
        subscriber = markerfill.Subscriber(endpoint, "walk", kinds=("live",), timeout_ms=5000)
        wait_joined(pub, subscriber)
        if ended_at is not None:
            details = {"next_sequence": ended_at,
                       "end_of_stream": {"frame_count": 3, "last_sequence": ended_at - 1}}
            pub.send_multipart([b"walk/status", markerfill._core.encode_status(
                "walk", 0, "", json.dumps(details))])
        for sequence in range(first, first + 5):
            pub.send_multipart([b"walk/live", markerfill._core.encode_frame(
                "walk", sequence, sequence + 1, 5, 1, np.zeros((4, 3)))])
        pub.send_multipart([b"walk/eos", markerfill._core.encode_end_of_stream("walk", 5, 5)])
        got = list(subscriber)
        assert len(got) == 5
        result = (subscriber.frames_before_join, subscriber.frames_lost)
        subscriber.close()
        pub.close()
        return result

    assert run(0) == (0, 0)
    assert run(40) == (40, 0)  # joined late: not lost
    assert run(20, ended_at=20) == (0, 0)  # the first frame of the run after an ended one
    assert run(23, ended_at=20) == (3, 0)


def test_subscriber_ends_at_the_status_that_reports_a_lost_end_of_stream():
    pub, endpoint = bound(zmq.PUB)
    subscriber = markerfill.Subscriber(endpoint, "walk", kinds=("live",), timeout_ms=5000)
    wait_joined(pub, subscriber)
    end = json.dumps({"end_of_stream": {"frame_count": 5, "last_sequence": 4}})
    # A previous run's end, before any frame of this one: not this stream's end.
    pub.send_multipart([b"walk/status", markerfill._core.encode_status("walk", 0, "", end)])
    for sequence in range(3):
        pub.send_multipart([b"walk/live", markerfill._core.encode_frame(
            "walk", sequence, sequence + 1, 5, 1, np.zeros((4, 3)))])
    pub.send_multipart([b"walk/status", markerfill._core.encode_status(
        "walk", 0, "", json.dumps({"next_sequence": 3}))])
    # Frames 3 and 4 and the EndOfStream are lost; the next status reports the end.
    pub.send_multipart([b"walk/status", markerfill._core.encode_status("walk", 0, "", end)])
    started = time.monotonic()
    got = list(subscriber)
    assert time.monotonic() - started < 4.0  # not the 5 s timeout
    assert [f.sequence for f in got] == [0, 1, 2]
    assert subscriber.ended_by == "status"
    assert subscriber.frames_lost == 2
    assert subscriber.end is None
    subscriber.close()
    pub.close()


def test_subscriber_without_until_eos_waits_for_its_timeout():
    pub, endpoint = bound(zmq.PUB)
    subscriber = markerfill.Subscriber(endpoint, "walk", kinds=("live",), timeout_ms=300,
                                       until_eos=False)
    wait_joined(pub, subscriber)
    pub.send_multipart([b"walk/live", markerfill._core.encode_frame(
        "walk", 0, 1, 5, 1, np.zeros((4, 3)))])
    pub.send_multipart([b"walk/eos", markerfill._core.encode_end_of_stream("walk", 1, 1)])
    assert len(list(subscriber)) == 1
    assert subscriber.ended_by == "timeout"
    subscriber.close()
    pub.close()


DAEMON = os.environ.get("MARKERFILL_DAEMON")


def wait_for_endpoints(daemon, log):
    """The (input, output) endpoints a starting markerfilld logs to `log` (its stdout file)."""
    for _ in range(100):
        log.seek(0)
        found = re.search(r"listening input=(\S+) output=(\S+)", log.read())
        if found:
            return found.groups()
        assert daemon.poll() is None, "markerfilld exited"
        time.sleep(0.1)
    raise AssertionError("markerfilld printed no endpoints")


@pytest.mark.skipif(not DAEMON or not os.path.exists(DAEMON), reason="MARKERFILL_DAEMON not set")
def test_producer_to_daemon_to_subscriber_equals_fill_lag(tmp_path, data_dir):
    # Frames are sent as fast as possible: --wait-for-fits keeps the frame-count refit schedule
    # of fill --lag (by default a late fit postpones its swap instead).
    lag, warmup = 10, 200
    trial = markerfill.read(data_dir / "ktk_derrick_tennis-serve-nan.c3d")
    log = open(tmp_path / "daemon.log", "w+")
    daemon = subprocess.Popen([DAEMON, "--input", "tcp://127.0.0.1:*", "--output",
                               "tcp://127.0.0.1:*", "--lag", str(lag), "--warmup", str(warmup),
                               "--output-hwm", "0", "--wait-for-fits"],
                              stdout=log, stderr=subprocess.STDOUT)
    try:
        endpoints = wait_for_endpoints(daemon, log)
        subscriber = markerfill.Subscriber(endpoints[1], "py_e2e", kinds=("smoothed",),
                                           timeout_ms=30000)
        time.sleep(1.0)  # let the subscription reach the daemon (ZeroMQ slow joiner)
        with markerfill.Producer(endpoints[0], "py_e2e", trial.labels, trial.rate,
                                 units=trial.units) as producer:
            for frame in trial.positions:
                producer.send(frame)
        received = {f.source_frame - 1: f for f in subscriber}
        subscriber.close()
    finally:
        daemon.terminate()
        daemon.wait(timeout=30)
    assert sorted(received) == list(range(trial.frame_count))
    expected = markerfill.fill(trial, lag=lag, warmup=warmup)
    positions_mm = np.stack([received[t].positions_mm for t in range(trial.frame_count)])
    np.testing.assert_allclose(positions_mm, expected.positions * 1000.0, rtol=0, atol=1e-6)
    filled = np.stack([received[t].states for t in range(trial.frame_count)])
    assert ((filled == markerfill.State.FILLED)
            == np.isin(expected.states, [markerfill.State.FILLED, markerfill.State.COASTED])).all()
    assert (filled == markerfill.State.FILLED).sum() > 0


@pytest.mark.skipif(not DAEMON or not os.path.exists(DAEMON), reason="MARKERFILL_DAEMON not set")
def test_curve_keys_let_the_owner_in_and_keep_a_stranger_out(cli, tmp_path, data_dir):
    for name in ("daemon", "alice", "stranger"):
        assert cli("keygen", tmp_path / name).returncode == 0
    (tmp_path / "allowed").write_text((tmp_path / "alice.pub").read_text())
    trial = markerfill.read(data_dir / "ktk_derrick_tennis-serve-nan.c3d")
    frames = trial.positions[:60]
    log = open(tmp_path / "daemon.log", "w+")
    daemon = subprocess.Popen([DAEMON, "--input", "tcp://127.0.0.1:*", "--output",
                               "tcp://127.0.0.1:*", "--curve-key", str(tmp_path / "daemon.key"),
                               "--curve-allow", str(tmp_path / "allowed")],
                              stdout=log, stderr=subprocess.STDOUT)
    alice = dict(curve_server_key_file=str(tmp_path / "daemon.pub"),
                 curve_key_file=str(tmp_path / "alice.key"))
    stranger = dict(curve_server_key_file=str(tmp_path / "daemon.pub"),
                    curve_key_file=str(tmp_path / "stranger.key"))
    try:
        endpoints = wait_for_endpoints(daemon, log)
        owner = markerfill.Subscriber(endpoints[1], "py_curve", kinds=("live",),
                                      timeout_ms=20000, **alice)
        outsider = markerfill.Subscriber(endpoints[1], "py_curve", kinds=("live",),
                                         timeout_ms=1500, **stranger)
        time.sleep(1.0)  # let the subscriptions reach the daemon (ZeroMQ slow joiner)
        with markerfill.Producer(endpoints[0], "py_curve", trial.labels, trial.rate,
                                 units=trial.units, **alice) as producer:
            for frame in frames:
                producer.send(frame)
        received = [f.source_frame for f in owner]
        leaked = [f.source_frame for f in outsider]
        owner.close()
        outsider.close()
    finally:
        daemon.terminate()
        daemon.wait(timeout=30)
    assert received == list(range(1, len(frames) + 1))
    assert leaked == []
    with pytest.raises(ValueError):
        markerfill.Subscriber("tcp://127.0.0.1:1", "x", curve_key_file=alice["curve_key_file"])


@pytest.mark.skipif(not DAEMON or not os.path.exists(DAEMON), reason="MARKERFILL_DAEMON not set")
def test_subscriber_reports_a_daemon_killed_and_restarted_on_the_same_ports(tmp_path):
    import threading

    def start(input_endpoint, output_endpoint, name):
        log = open(tmp_path / name, "w+")
        daemon = subprocess.Popen([DAEMON, "--input", input_endpoint, "--output",
                                   output_endpoint, "--warmup", "30"],
                                  stdout=log, stderr=subprocess.STDOUT)
        return daemon, wait_for_endpoints(daemon, log)

    first, (input_endpoint, output_endpoint) = start("tcp://127.0.0.1:*", "tcp://127.0.0.1:*",
                                                     "first.log")
    second = None
    labels = ["A", "B", "C"]
    subscriber = markerfill.Subscriber(output_endpoint, "py_restart", kinds=("live",),
                                       timeout_ms=20000)
    time.sleep(1.0)  # let the subscription reach the daemon (ZeroMQ slow joiner)
    failures = []

    def produce():
        try:
            with markerfill.Producer(input_endpoint, "py_restart", labels, 200.0,
                                     metadata_period_s=0.2, timeout_ms=10000) as producer:
                start_s = time.monotonic()
                for t in range(800):  # 4 s at 200 Hz
                    time.sleep(max(0.0, start_s + t / 200.0 - time.monotonic()))
                    producer.send(np.array([[100.0 + t, 0, 1000], [0, 200.0, 1000],
                                            [0, 0, 1300.0 + t]]))
        except Exception as error:  # noqa: BLE001  (reported by the test thread)
            failures.append(error)

    producer_thread = threading.Thread(target=produce)
    producer_thread.start()
    try:
        time.sleep(1.5)
        first.kill()  # SIGKILL: no flush, no final status
        first.wait(timeout=10)
        time.sleep(1.0)
        second, _ = start(input_endpoint, output_endpoint, "second.log")
        received = [f for f in subscriber]
        producer_thread.join(timeout=60)
    finally:
        subscriber.close()
        for daemon in (first, second):
            if daemon is not None and daemon.poll() is None:
                daemon.terminate()
                daemon.wait(timeout=30)
    assert not failures, failures
    assert subscriber.end is not None, "no end of stream from the restarted daemon"
    assert subscriber.session_changed
    assert len(subscriber.session_changes) == 1
    change = subscriber.session_changes[0]
    assert change.from_session != change.to_session and change.lost > 0
    assert subscriber.frames_lost >= change.lost
    assert len(received) + subscriber.frames_lost >= 800 - 5, (len(received),
                                                             subscriber.frames_lost)
