"""markerfill.Producer and markerfill.Subscriber on a fleet's Redis (docs/fleet.md): a real
redis-server and a real markerfilld worker (skipped when either or python3-redis is missing)."""

import os
import shutil
import socket
import subprocess
import time

import numpy as np
import pytest

import markerfill
from markerfill import wire

redis = pytest.importorskip("redis")  # python3-redis is in scripts/install-deps

DAEMON = os.environ.get("MARKERFILL_DAEMON")
REDIS_SERVER = shutil.which("redis-server")
needs_fleet = pytest.mark.skipif(
    not DAEMON or not os.path.exists(DAEMON) or not REDIS_SERVER,
    reason="needs MARKERFILL_DAEMON and redis-server (apt-get install redis-server)")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RedisServer:
    def __init__(self, directory, port=None):
        self.port = port or free_port()
        self.directory = directory
        self.process = None
        self.start()

    def start(self):
        # Append-only, so a restart keeps the streams (as a fleet's Redis would).
        self.process = subprocess.Popen(
            [REDIS_SERVER, "--port", str(self.port), "--bind", "127.0.0.1", "--save", "",
             "--appendonly", "yes", "--dir", str(self.directory)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        client = redis.Redis(port=self.port)
        for _ in range(200):
            try:
                client.ping()
                return
            except redis.ConnectionError:
                time.sleep(0.025)
        raise AssertionError("redis-server did not start")

    def stop(self):
        if self.process and self.process.poll() is None:
            self.process.terminate()
            self.process.wait(timeout=30)

    @property
    def url(self):
        return f"redis://127.0.0.1:{self.port}"


@pytest.fixture
def redis_server(tmp_path):
    server = RedisServer(tmp_path)
    yield server
    server.stop()


def start_worker(url, tmp_path, *args):
    log = open(tmp_path / "worker.log", "w")
    return subprocess.Popen([DAEMON, "--redis", url, "--worker-name", "py", *map(str, args)],
                            stdout=log, stderr=subprocess.STDOUT)


def stop(process):
    process.terminate()
    try:
        process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def test_redis_urls_are_parsed_and_wrong_ones_refused():
    assert markerfill.live.parse_redis_url("redis://127.0.0.1:6380") == ("127.0.0.1", 6380)
    assert markerfill.live.parse_redis_url("redis://cache.lab") == ("cache.lab", 6379)
    for bad in ("redis://", "redis://host:0", "redis://host:99999", "redis://host:port",
                "tcp://127.0.0.1:5555"):
        with pytest.raises(ValueError):
            markerfill.live.parse_redis_url(bad)
    with pytest.raises(ValueError, match="status --redis"):
        markerfill.Subscriber("redis://127.0.0.1:1", "s", kinds=("status",))
    with pytest.raises(ValueError, match="CURVE"):
        markerfill.Producer("redis://127.0.0.1:1", "s", ["a"], 100.0, curve_key_file="k.key")


def test_producer_appends_the_wire_messages_to_the_fleet_input_stream(redis_server):
    labels = ["A", "B"]
    with markerfill.Producer(redis_server.url, "walk", labels, 100.0, units="m") as producer:
        producer.send(np.array([[1.0, 2.0, 3.0], [np.nan, 0.0, 0.0]]))
        producer.send(np.array([[1.5, 2.0, 3.0], [4.0, 5.0, 6.0]]))
    client = redis.Redis(port=redis_server.port)
    assert client.smembers("markerfill:streams") == {b"walk"}
    entries = client.xrange("markerfill:in:walk")
    messages = [wire.decode(fields[b"m"]) for _, fields in entries]
    assert [type(m).__name__ for m in messages] == ["Metadata", "Frame", "Frame", "EndOfStream"]
    assert messages[0].marker_names == labels and messages[0].rate_hz == 100.0
    np.testing.assert_array_equal(messages[1].positions_mm[0], [1000.0, 2000.0, 3000.0])
    assert np.isnan(messages[1].positions_mm[1]).all()
    assert messages[1].states[1] == wire.MarkerState.MISSING
    assert [m.sequence for m in messages[1:3]] == [0, 1]
    assert messages[3].frame_count == 2 and messages[3].last_source_frame == 2


def test_producer_without_redis_raises_timeout_error_naming_the_url():
    url = f"redis://127.0.0.1:{free_port()}"
    producer = markerfill.Producer(url, "walk", ["A"], 100.0, timeout_ms=300)
    with pytest.raises(TimeoutError, match=url):
        producer.send(np.zeros((1, 3)))


@needs_fleet
def test_producer_to_a_fleet_worker_to_subscriber_equals_fill_lag(tmp_path, data_dir,
                                                                   redis_server):
    # A fleet waits for each fit at its swap frame, so its output is fill --lag's bit for bit.
    lag, warmup = 10, 200
    trial = markerfill.read(data_dir / "ktk_derrick_tennis-serve-nan.c3d")
    worker = start_worker(redis_server.url, tmp_path, "--lag", lag, "--warmup", warmup)
    try:
        with markerfill.Producer(redis_server.url, "py_fleet", trial.labels, trial.rate,
                                 units=trial.units) as producer:
            for frame in trial.positions:
                producer.send(frame)
        # Started after the producer ended: the fleet's output is a log, nothing is missed.
        with markerfill.Subscriber(redis_server.url, "py_fleet", kinds=("live", "smoothed"),
                                   timeout_ms=120000) as subscriber:
            received = {True: [], False: []}
            for frame in subscriber:
                received[frame.smoothed].append(frame)
        assert subscriber.ended_by == "eos"
        assert subscriber.frames_lost == 0
        assert subscriber.labels == trial.labels
    finally:
        stop(worker)
    for smoothed in (True, False):
        frames = received[smoothed]
        assert [f.source_frame for f in frames] == list(range(1, trial.frame_count + 1))
        assert [f.sequence for f in frames] == list(range(trial.frame_count))
    expected = markerfill.fill(trial, lag=lag, warmup=warmup)
    positions_mm = np.stack([f.positions_mm for f in received[True]])
    np.testing.assert_allclose(positions_mm, expected.positions * 1000.0, rtol=0, atol=1e-6)
    states = np.stack([f.states for f in received[True]])
    assert ((states == markerfill.State.FILLED)
            == np.isin(expected.states, [markerfill.State.FILLED, markerfill.State.COASTED])).all()
    assert (states == markerfill.State.FILLED).sum() > 0


@needs_fleet
def test_subscriber_resumes_after_a_redis_restart_with_nothing_lost_or_repeated(
        tmp_path, data_dir, redis_server):
    trial = markerfill.read(data_dir / "ktk_derrick_tennis-serve-nan.c3d")
    worker = start_worker(redis_server.url, tmp_path)
    subscriber = markerfill.Subscriber(redis_server.url, "py_restart", kinds=("live",),
                                       timeout_ms=120000)
    try:
        producer = markerfill.Producer(redis_server.url, "py_restart", trial.labels, trial.rate,
                                       units=trial.units, timeout_ms=20000)
        half = trial.frame_count // 2
        for frame in trial.positions[:half]:
            producer.send(frame)
        frames = []
        for frame in subscriber:
            frames.append(frame)
            if len(frames) == half // 2:
                break
        redis_server.stop()
        # Reading on while Redis is away: what was fetched, then timeouts, never an exception.
        while (message := subscriber.receive(timeout_ms=300)) is not None:
            if isinstance(message, wire.Frame):
                frames.append(message)
        assert subscriber.reconnects >= 1
        redis_server.start()  # same port, the append-only file brings the streams back
        for frame in trial.positions[half:]:
            producer.send(frame)
        producer.close()
        frames.extend(subscriber)
        assert subscriber.ended_by == "eos"
        assert subscriber.frames_lost == 0
    finally:
        subscriber.close()
        stop(worker)
    assert [f.source_frame for f in frames] == list(range(1, trial.frame_count + 1))


@needs_fleet
def test_an_ended_stream_frees_its_keys_after_the_release_period(tmp_path, data_dir,
                                                                 redis_server):
    # Input and checkpoint go, the lease is released, the outputs stay for late readers a while.
    release_ms = 300
    trial = markerfill.read(data_dir / "ktk_derrick_tennis-serve-nan.c3d")
    worker = start_worker(redis_server.url, tmp_path, "--stream-release-ms", release_ms)
    client = redis.Redis(port=redis_server.port)
    try:
        with markerfill.Producer(redis_server.url, "py_end", trial.labels, trial.rate,
                                 units=trial.units) as producer:
            for frame in trial.positions[:300]:
                producer.send(frame)
        deadline = time.monotonic() + 60
        while client.exists("markerfill:in:py_end") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not client.exists("markerfill:in:py_end", "markerfill:ckpt:py_end",
                                 "markerfill:owner:py_end")
        assert b"py_end" not in client.smembers("markerfill:streams")
        for kind in ("live", "smoothed", "meta"):
            ttl_ms = client.pttl(f"markerfill:out:py_end:{kind}")
            assert 0 < ttl_ms <= 20 * release_ms, kind
        with markerfill.Subscriber(redis_server.url, "py_end", kinds=("smoothed",),
                                   timeout_ms=10000) as late:
            assert len(list(late)) == 300 and late.ended_by == "eos"
    finally:
        stop(worker)
