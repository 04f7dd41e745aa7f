"""Live streams over ZeroMQ (python3-zmq) or a fleet's Redis (python3-redis): Subscriber reads
what markerfilld publishes, Producer pushes frames from your own capture code to its input.

Decoding is markerfill.wire (the same module as clients/python/markerfill_client.py);
encoding is the C++ protocol library's, as `markerfill replay` sends it.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from typing import Iterable, Iterator, Optional, Sequence, Union

import numpy as np

from . import _core, wire
from .wire import (DecodeError, EndOfStream, Frame, MarkerState, Metadata,  # noqa: F401
                   SessionChange, Status)


def _state_table() -> np.ndarray:
    from . import State  # the package's one sample-state enum

    table = np.full(256, State.MISSING, dtype=np.uint8)  # unknown values: no usable sample
    table[wire.MarkerState.UNSET] = State.MISSING
    table[wire.MarkerState.OBSERVED] = State.OBSERVED
    table[wire.MarkerState.MISSING] = State.MISSING
    table[wire.MarkerState.FILLED_LIVE] = State.FILLED  # Frame.smoothed tells live from smoothed
    table[wire.MarkerState.FILLED_SMOOTHED] = State.FILLED
    table[wire.MarkerState.UNFILLABLE] = State.UNFILLABLE
    table[wire.MarkerState.INPUT_REJECTED] = State.REJECTED
    table[wire.MarkerState.SOURCE_FILLED] = State.SOURCE_FILLED
    return table


_STATE_FROM_WIRE: Optional[np.ndarray] = None

# How long a Subscriber that learnt the end from a status waits for the EndOfStream behind it.
_END_OF_STREAM_GRACE_S = 1.0

# A fleet's keys (protocol/README.md §13, redis/include/markerfill/redis/fleet.hpp).
_REDIS_STREAMS_KEY = "markerfill:streams"
_REDIS_FIELD = b"m"
# An XREAD BLOCK waits at most this long, so a lost connection or Ctrl-C is noticed.
_REDIS_BLOCK_SLICE_MS = 500


def is_redis_url(endpoint: str) -> bool:
    """True for a fleet's Redis, ``redis://HOST[:PORT]``."""
    return isinstance(endpoint, str) and endpoint.startswith("redis://")


def parse_redis_url(url: str):
    """(host, port) of ``redis://HOST[:PORT]`` (port 6379 by default); ValueError otherwise."""
    rest = url[len("redis://"):] if is_redis_url(url) else None
    if rest:
        rest = rest.rstrip("/")
        host, sep, port_text = rest.rpartition(":")
        if not sep:
            host, port_text = rest, "6379"
        if host.startswith("[") and host.endswith("]"):
            host = host[1:-1]
        if host and port_text.isdigit() and 0 < int(port_text) < 65536:
            return host, int(port_text)
    raise ValueError(f"not a Redis URL (redis://HOST:PORT): {url!r}")


def _redis_client(url: str, socket_timeout_s: float):
    try:
        import redis
    except ImportError:
        raise ImportError("a redis:// endpoint needs the redis package "
                          "(apt-get install python3-redis)") from None
    host, port = parse_redis_url(url)
    return redis, redis.Redis(host=host, port=port, socket_connect_timeout=1.0,
                              socket_timeout=socket_timeout_s)


class _ZmqInput:
    """A SUB socket on markerfilld's output: (topic, payload) per message."""

    def __init__(self, endpoint, stream, subscribed, context, curve_server_key_file,
                 curve_key_file):
        import zmq

        self._zmq = zmq
        self._context = context if context is not None else zmq.Context.instance()
        self._socket = self._context.socket(zmq.SUB)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.RCVHWM, 0)
        # Started before the daemon listens, retry the connection soon (ZeroMQ's default 100 ms
        # can miss a whole fast stream), protocol/README.md §7.
        self._socket.setsockopt(zmq.RECONNECT_IVL, 5)
        wire.apply_curve_client(self._socket, curve_server_key_file, curve_key_file)
        for kind in sorted(subscribed):
            self._socket.setsockopt(zmq.SUBSCRIBE, wire.topic(stream, kind).encode("ascii"))
        self._socket.connect(endpoint)

    def next(self, timeout_ms):
        """[topic, payload] (the message parts as received), or None after timeout_ms."""
        if timeout_ms is not None and not self._socket.poll(timeout_ms, self._zmq.POLLIN):
            return None
        return self._socket.recv_multipart()

    def close(self):
        self._socket.close(linger=0)


class _RedisInput:
    """XREAD of a fleet's output streams (docs/fleet.md): the Metadata stream and one stream per
    frame topic, from ``start_id`` on (a durable log: a late or reconnecting reader resumes where
    it stopped). The EndOfStream is on every frame stream; it is passed on once, when every
    subscribed frame stream has delivered it."""

    def __init__(self, url, stream, frame_kinds, start_id):
        self._redis, self._client = _redis_client(url, 2.0 + _REDIS_BLOCK_SLICE_MS / 1000.0)
        self.url = url
        self._meta_key = f"markerfill:out:{stream}:meta"
        self._frame_keys = [f"markerfill:out:{stream}:{kind}" for kind in frame_kinds]
        self._ids = {key: start_id for key in [self._meta_key, *self._frame_keys]}
        self._ready = collections.deque()
        self._ends_seen = set()
        self.reconnects = 0
        self._connected = True

    def _fetch(self, block_ms):
        try:
            reply = self._client.xread(self._ids, count=1024, block=max(1, block_ms))
        except (self._redis.ConnectionError, self._redis.TimeoutError):
            if self._connected:
                self.reconnects += 1
            self._connected = False
            time.sleep(min(block_ms, 200) / 1000.0)  # redis-py reconnects on the next command
            return
        self._connected = True
        entries = []
        for key, items in reply or []:
            key = key.decode() if isinstance(key, bytes) else key
            for entry_id, fields in items:
                entry_id = entry_id.decode() if isinstance(entry_id, bytes) else entry_id
                self._ids[key] = entry_id
                payload = fields.get(_REDIS_FIELD)
                if payload is not None:
                    entries.append((key != self._meta_key, _stream_id(entry_id), key, payload))
        # Metadata first: a frame never names a model version published after it.
        entries.sort(key=lambda e: (e[0], e[1]))
        for _, _, key, payload in entries:
            if self._is_end(payload):
                self._ends_seen.add(key)
                if not self._ends_seen.issuperset(self._frame_keys):
                    continue
                self._ends_seen = set()
            self._ready.append([None, payload])

    @staticmethod
    def _is_end(payload):
        try:
            return wire.peek_header(payload).type == wire.MessageType.END_OF_STREAM
        except DecodeError:
            return False

    def next(self, timeout_ms):
        deadline = None if timeout_ms is None else time.monotonic() + timeout_ms / 1000.0
        while not self._ready:
            left_ms = _REDIS_BLOCK_SLICE_MS
            if deadline is not None:
                left_ms = min(left_ms, int((deadline - time.monotonic()) * 1000))
                if left_ms <= 0:
                    return None
            self._fetch(left_ms)
        return self._ready.popleft()

    def close(self):
        self._client.close()


def _stream_id(text):
    ms, _, seq = text.partition("-")
    return (int(ms), int(seq or 0))


def states_from_wire(states: np.ndarray) -> np.ndarray:
    """markerfill.State values (uint8) of an array of wire MarkerState values."""
    global _STATE_FROM_WIRE
    if _STATE_FROM_WIRE is None:
        _STATE_FROM_WIRE = _state_table()
    return _STATE_FROM_WIRE[np.asarray(states, dtype=np.uint8)]


class Subscriber:
    """Frames of one stream as markerfilld publishes them.

        with markerfill.Subscriber("tcp://127.0.0.1:5556", "walk", kinds=("smoothed",)) as sub:
            for frame in sub:                  # markerfill.wire.Frame
                frame.positions_mm             # (markers, 3) float64, NaN = no estimate
                frame.states, frame.sd_mm      # (markers,) uint8 markerfill.State, float32 or None
                sub.labels                     # marker names of the latest Metadata

    Frame states are ``markerfill.State`` values, as ``fill`` returns them (FILLED for a live
    or a smoothed estimate: ``frame.smoothed`` tells which); ``frame.wire_states`` keeps the
    wire's MarkerState values (protocol/README.md).

    kinds: topic kinds to yield: "live", "smoothed", "meta", "status", "eos" (and
    "daemon_status"). Metadata is always subscribed to (for ``labels``); End of stream and the
    stream status too when ``until_eos``: iteration then stops at the EndOfStream, or, when that
    message was lost, at the next stream status that reports the end (``end_of_stream`` in its
    details); frames lost at the end are counted from its ``last_sequence``. A status reporting
    an end before any frame arrived is a previous run's and is ignored. Only Frames are yielded
    unless ``messages=True`` (then every message of the requested kinds is).
    timeout_ms: stop after this long without a message (None = wait for ever; the daemon
    publishes a stream status every second, so a stream that ended is noticed either way).
    ``ended_by`` says what ended iteration: "eos", "status", "timeout" or None.
    The receive high-water mark is 0 (no limit), as protocol/README.md asks of subscribers: a
    burst waits in this process instead of being dropped by the daemon.
    Undecodable messages are skipped (strict=True raises markerfill.wire.DecodeError).
    curve_server_key_file (the daemon's NAME.pub) with curve_key_file (our NAME.key, from
    `markerfill keygen`) connect with CURVE to a daemon started with --curve-key.

    Losses, per frame topic (live and smoothed each count 0, 1, 2, ...): ``frames_lost`` is the
    frames skipped in the daemon's sequence since the first frame seen. A daemon restart (a new
    ``session_id``: its sequences start at 0 again) is a loss too: it counts the new session's
    first sequence, or the producer's source frames skipped across the change when more, and is
    listed in ``session_changes`` (``session_changed`` is True after one).
    A subscriber that joins a running stream late does not count what was published before its
    first frame as lost: ``frames_before_join`` is that number (the first frame's sequence, as
    a session starts at 0, or from the ``next_sequence`` of a status of the stream's previous,
    ended run seen before it), 0 for a subscriber that was there from the start.
    """

    def __init__(self, endpoint: str, stream: str, kinds: Iterable[str] = ("live",), *,
                 until_eos: bool = True, timeout_ms: Optional[int] = None,
                 messages: bool = False, strict: bool = False, context=None,
                 curve_server_key_file: Optional[str] = None,
                 curve_key_file: Optional[str] = None, start_id: str = "0-0"):
        self.endpoint = endpoint
        self.stream = stream
        self.kinds = tuple(kinds)
        for kind in self.kinds:
            wire.topic(stream, kind)  # raises ValueError for a bad stream or kind
        self.until_eos = until_eos
        self.timeout_ms = timeout_ms
        self.messages = messages
        self.strict = strict
        self.metadata: Optional[Metadata] = None
        self.end: Optional[EndOfStream] = None
        self.ended_by: Optional[str] = None
        self._losses = wire.LossCounter()
        self._last_sequence: dict = {}  # smoothed -> (session, last sequence received)
        self._joined_late: dict = {}  # smoothed -> frames published before the first received
        self._run_start = None  # (session, first sequence of the next run) from a status
        if is_redis_url(endpoint):
            unsupported = [k for k in self.kinds if k not in ("live", "smoothed", "meta", "eos")]
            if unsupported:
                raise ValueError(f"kinds {unsupported} are not on a fleet's Redis (its status: "
                                 "`markerfill status --redis URL`)")
            if curve_server_key_file or curve_key_file:
                raise ValueError("CURVE keys are for ZeroMQ endpoints, not redis://")
            frame_kinds = [k for k in ("live", "smoothed") if k in self.kinds]
            if not frame_kinds and (until_eos or "eos" in self.kinds):
                frame_kinds = ["live"]  # the EndOfStream is on the frame streams
            self._input = _RedisInput(endpoint, stream, frame_kinds, start_id)
        else:
            subscribed = set(self.kinds) | {"meta"} | ({"eos", "status"} if until_eos else set())
            self._input = _ZmqInput(endpoint, stream, subscribed, context,
                                    curve_server_key_file, curve_key_file)

    @property
    def labels(self) -> Optional[list]:
        """Marker names of the latest Metadata (None before one arrived)."""
        return None if self.metadata is None else list(self.metadata.marker_names)

    def receive(self, timeout_ms: Optional[int] = None):
        """The next decoded message of this stream (any subscribed kind), or None on timeout."""
        while True:
            parts = self._input.next(timeout_ms)
            if parts is None:
                return None
            try:
                if len(parts) != 2:
                    raise DecodeError("bad_length", f"{len(parts)} message parts, expected 2")
                message = wire.decode(parts[1])
                if parts[0] is None:  # Redis: one key per stream and topic, no topic part
                    if message.stream != self.stream:
                        raise DecodeError("bad_name", f"stream {message.stream!r} on the "
                                          f"stream {self.stream!r}'s key")
                else:
                    topic_text = parts[0].decode("ascii", "replace")
                    parsed = wire.parse_topic(topic_text)
                    if parsed is None or parsed != (message.stream, wire.publish_kind(message)):
                        raise DecodeError("bad_name",
                                          f"topic {topic_text!r} disagrees with payload")
            except DecodeError:
                if self.strict:
                    raise
                continue
            if isinstance(message, Frame):
                if message.smoothed not in self._joined_late:
                    start = self._run_start
                    expected = start[1] if start and start[0] == message.session_id else 0
                    self._joined_late[message.smoothed] = max(0, message.sequence - expected)
                self._losses.observe(message)
                self._last_sequence[message.smoothed] = (message.session_id, message.sequence)
                wire_states = message.states
                message = dataclasses.replace(message, states=states_from_wire(wire_states))
                message.wire_states = wire_states
            elif isinstance(message, Metadata):
                self.metadata = message
            elif isinstance(message, EndOfStream):
                self.end = message
            elif isinstance(message, Status) and not self._joined_late:
                self._note_run_start(message)
            return message

    def _note_run_start(self, status: Status) -> None:
        """A status of the stream's ended run before our first frame: the next run starts at
        its ``next_sequence``."""
        details = status.details
        if status.stream != self.stream or not isinstance(details, dict):
            return
        following = details.get("next_sequence")
        if isinstance(details.get("end_of_stream"), dict) and isinstance(following, int):
            self._run_start = (status.session_id, following)

    def _status_end(self, status: Status) -> bool:
        """True when ``status`` reports the end of the stream whose frames we received; counts
        the frames lost after the last one received."""
        if status.stream != self.stream or not isinstance(status.details, dict):
            return False
        end = status.details.get("end_of_stream")
        if not isinstance(end, dict) or not self._last_sequence:
            return False
        last = end.get("last_sequence")
        for session, sequence in self._last_sequence.values():
            if session != status.session_id:
                return False  # another daemon session's run
            if isinstance(last, int) and last < sequence:
                return False  # an earlier run's end: frames after it already arrived
        if isinstance(last, int):
            for session, sequence in self._last_sequence.values():
                self._losses.frames_lost += last - sequence
        self._last_sequence = {}
        return True

    @property
    def frames_lost(self) -> int:
        """Frames skipped in the daemon's sequence, a daemon restart included."""
        return self._losses.frames_lost

    @property
    def frames_before_join(self) -> int:
        """Frames of the daemon session published before the first one received (a late join;
        not in ``frames_lost``); the larger of the live and smoothed counts."""
        return max(self._joined_late.values(), default=0)

    @property
    def session_changes(self) -> list:
        """markerfill.wire.SessionChange of each daemon restart seen, in order."""
        return self._losses.session_changes

    @property
    def session_changed(self) -> bool:
        """True once a frame of another daemon session than the first arrived."""
        return bool(self._losses.session_changes)

    def __iter__(self) -> Iterator[Union[Frame, Metadata, EndOfStream, Status]]:
        self.ended_by = None
        while True:
            message = self.receive(self.timeout_ms)
            if message is None:
                self.ended_by = "timeout"
                return
            kind = wire.publish_kind(message)
            if kind in self.kinds and (self.messages or isinstance(message, Frame)):
                yield message
            if not self.until_eos:
                continue
            if isinstance(message, EndOfStream):
                self._last_sequence = {}
                self.ended_by = "eos"
                return
            if isinstance(message, Status) and self._status_end(message):
                # The daemon publishes that status just before the EndOfStream too: give the
                # EndOfStream a moment to arrive, so ``end`` is set when it was not lost.
                self.ended_by = "status"
                deadline = time.monotonic() + _END_OF_STREAM_GRACE_S
                while (left := deadline - time.monotonic()) > 0:
                    late = self.receive(max(1, int(left * 1000)))
                    if late is None:
                        break
                    if isinstance(late, EndOfStream):
                        self.ended_by = "eos"
                        break
                return

    @property
    def reconnects(self) -> int:
        """Times the connection to a fleet's Redis was lost (and resumed); 0 for ZeroMQ."""
        return getattr(self._input, "reconnects", 0)

    def close(self) -> None:
        self._input.close()

    def __enter__(self) -> "Subscriber":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Producer:
    """Pushes frames of one stream to markerfilld's input (a PUSH socket to its PULL endpoint),
    as `markerfill replay` does: Metadata first, then one Frame per ``send``, EndOfStream on
    ``close``.

        with markerfill.Producer("tcp://127.0.0.1:5555", "walk", labels, rate=100) as out:
            for frame in capture():     # (markers, 3) positions in ``units``, NaN = missing
                out.send(frame)

    A marker with any non-finite coordinate is sent as missing. Positions are converted from
    ``units`` to the wire's millimetres. ``send`` blocks while the daemon's queue is full and
    raises TimeoutError after ``timeout_ms`` without progress. CURVE keys as for Subscriber.

    A fleet's Redis (``redis://HOST:PORT``, docs/fleet.md) takes each message as one entry of
    ``markerfill:in:<stream>`` (``XADD MAXLEN ~ redis_max_len``, default 10 min of frames), as
    ``markerfill replay --to redis://`` does; a lost connection is retried until ``timeout_ms``.
    """

    def __init__(self, endpoint: str, stream: str, labels: Sequence[str], rate: float, *,
                 units: str = "mm", source: str = "markerfill python", timeout_ms: int = 5000,
                 metadata_period_s: float = 1.0, context=None,
                 curve_server_key_file: Optional[str] = None,
                 curve_key_file: Optional[str] = None,
                 redis_max_len: Optional[int] = None):
        if not wire.is_valid_stream_name(stream):
            raise ValueError(f"invalid stream name {stream!r}")
        self.stream = stream
        self.labels = list(labels)
        self.rate = float(rate)
        self._mm_per_unit = _core.millimetres_per_unit(units)
        self._metadata_version = 1
        self._metadata = _core.encode_metadata(stream, self._metadata_version, self.labels,
                                               self.rate, source)
        self._metadata_period_s = metadata_period_s
        self._next_metadata = 0.0
        self.frames_sent = 0
        self._last_source_frame = 0
        self._closed = False
        if is_redis_url(endpoint):
            if curve_server_key_file or curve_key_file:
                raise ValueError("CURVE keys are for ZeroMQ endpoints, not redis://")
            max_len = (int(redis_max_len) if redis_max_len is not None
                       else math.ceil(max(self.rate, 1.0) * 600.0))
            if max_len <= 0:
                raise ValueError("redis_max_len must be positive")
            self._output = _RedisOutput(endpoint, stream, max_len, timeout_ms)
        else:
            self._output = _ZmqOutput(endpoint, context, timeout_ms, curve_server_key_file,
                                      curve_key_file)

    def _send(self, data: bytes, what: str) -> None:
        self._output.send(data, what)

    def send(self, positions: np.ndarray, source_frame: Optional[int] = None,
             capture_time_ns: Optional[int] = None) -> None:
        """Sends one (markers, 3) frame. source_frame defaults to 1, 2, 3, ...; capture time to
        now (ns since the Unix epoch)."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.shape != (len(self.labels), 3):
            raise ValueError(f"frame must be a ({len(self.labels)}, 3) array, "
                             f"got shape {positions.shape}")
        now = time.monotonic()
        if now >= self._next_metadata:  # first, and periodically for late joiners
            self._send(self._metadata, "metadata")
            self._next_metadata = now + self._metadata_period_s
        source = self.frames_sent + 1 if source_frame is None else int(source_frame)
        stamp = time.time_ns() if capture_time_ns is None else int(capture_time_ns)
        data = _core.encode_frame(self.stream, self.frames_sent, source, stamp,
                                  self._metadata_version, positions * self._mm_per_unit)
        self._send(data, "frame")
        self.frames_sent += 1
        self._last_source_frame = source

    def close(self) -> None:
        """Sends EndOfStream (once) and closes the socket."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.frames_sent:
                self._send(_core.encode_end_of_stream(self.stream, self.frames_sent,
                                                      self._last_source_frame), "end-of-stream")
        finally:
            self._output.close()

    @property
    def reconnects(self) -> int:
        """Times the connection to a fleet's Redis was lost and made again; 0 for ZeroMQ."""
        return getattr(self._output, "reconnects", 0)

    def __enter__(self) -> "Producer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _ZmqOutput:
    """A PUSH socket to markerfilld's input."""

    def __init__(self, endpoint, context, timeout_ms, curve_server_key_file, curve_key_file):
        import zmq

        self._zmq = zmq
        self._context = context if context is not None else zmq.Context.instance()
        self._socket = self._context.socket(zmq.PUSH)
        self._socket.setsockopt(zmq.SNDHWM, 1000)
        self._socket.setsockopt(zmq.IMMEDIATE, 1)
        self._socket.setsockopt(zmq.SNDTIMEO, int(timeout_ms))
        self._socket.setsockopt(zmq.LINGER, int(timeout_ms))
        wire.apply_curve_client(self._socket, curve_server_key_file, curve_key_file)
        self._socket.connect(endpoint)

    def send(self, data, what):
        try:
            self._socket.send(data)
        except self._zmq.Again:
            raise TimeoutError(f"the daemon accepted no {what}") from None

    def close(self):
        self._socket.close()


class _RedisOutput:
    """XADD of each message to a fleet's input stream; the stream named in markerfill:streams."""

    def __init__(self, url, stream, max_len, timeout_ms):
        self._redis, self._client = _redis_client(url, max(0.1, timeout_ms / 1000.0))
        self.url = url
        self._stream = stream
        self._key = f"markerfill:in:{stream}"
        self._max_len = max_len
        self._timeout_s = timeout_ms / 1000.0
        self._announced = False
        self.reconnects = 0

    def send(self, data, what):
        give_up = time.monotonic() + self._timeout_s
        backoff_s = 0.05
        while True:
            try:
                if not self._announced:
                    self._client.sadd(_REDIS_STREAMS_KEY, self._stream)
                    self._announced = True
                self._client.xadd(self._key, {_REDIS_FIELD: data}, maxlen=self._max_len,
                                  approximate=True)
                return
            except (self._redis.ConnectionError, self._redis.TimeoutError) as error:
                # An XADD whose reply was lost may have landed: the worker drops the repeat by
                # its sequence (docs/fleet.md), as for `markerfill replay --to redis://`.
                if time.monotonic() >= give_up:
                    raise TimeoutError(f"Redis at {self.url} accepted no {what}: {error}") from None
                self.reconnects += 1
                self._announced = False
                time.sleep(backoff_s)
                backoff_s = min(backoff_s * 2, 1.0)

    def close(self):
        self._client.close()
