#!/usr/bin/env python3
"""Decoder and ZeroMQ subscriber for the markerfill wire protocol, version 2.

The format is specified in protocol/README.md. This module mirrors the C++ decoder in
protocol/: the same checks, in the same order, with the same error names (DecodeError.code).

Needs numpy; subscribing also needs pyzmq (Debian: python3-numpy, python3-zmq).

    python3 markerfill_client.py tcp://localhost:5556 walk
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import json
import math
import struct
import sys
from typing import Any, Iterable, Iterator, Optional, Sequence, Tuple, Union

import numpy as np

PROTOCOL_VERSION = 2
MAGIC = b"MKFL"
FIXED_HEADER_BYTES = 13
MAX_STREAM_NAME_BYTES = 64
BODY_ALIGNMENT = 8
FRAME_FIXED_BODY_BYTES = 56
END_OF_STREAM_BODY_BYTES = 24
DEFAULT_MAX_MESSAGE_BYTES = 16 << 20
DEFAULT_MAX_JSON_BODY_BYTES = 1 << 20
MAX_JSON_DEPTH = 64
MAX_MARKER_NAME_BYTES = 255
WIRE_LENGTH_UNIT = "mm"
DAEMON_STATUS_TOPIC = "$daemon/status"

FRAME_FLAG_HAS_SD = 0x01
FRAME_FLAG_SMOOTHED = 0x02

# Per-marker predictor bits of a Frame (protocol/README.md §3).
PREDICTOR_SUBSPACE = 0x01
PREDICTOR_RELATIONAL = 0x02
PREDICTOR_SPLINE = 0x04
PREDICTOR_LOCAL = 0x08
PREDICTOR_EXEMPLAR = 0x10
PREDICTOR_BITS_DEFINED = 0x1F

_STREAM_CHARS = frozenset(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_.-")
_MODEL_STATES = ("none", "collecting", "training", "ready", "failed")
_CONTROL_REQUESTS = ("metadata", "status")
_U32_MAX = 2**32 - 1
_U64_MAX = 2**64 - 1
_I64_MIN = -(2**63)
_I64_MAX = 2**63 - 1


class MessageType(enum.IntEnum):
    FRAME = 1
    METADATA = 2
    END_OF_STREAM = 3
    STATUS = 4
    CONTROL = 5


class MarkerState(enum.IntEnum):
    UNSET = 0
    OBSERVED = 1
    MISSING = 2
    FILLED_LIVE = 3
    FILLED_SMOOTHED = 4
    UNFILLABLE = 5
    INPUT_REJECTED = 6
    SOURCE_FILLED = 7


_MAX_MARKER_STATE = max(MarkerState)

# Topic suffix per kind; "daemon_status" is the whole topic $daemon/status.
TOPIC_KINDS = ("live", "smoothed", "meta", "status", "eos")


class DecodeError(ValueError):
    """Bytes that are not a valid message. `code` is the C++ DecodeError name."""

    def __init__(self, code: str, detail: str = ""):
        super().__init__(f"{code}: {detail}" if detail else code)
        self.code = code
        self.detail = detail


@dataclasses.dataclass
class Header:
    version: int
    type: MessageType
    flags: int
    total_length: int
    stream: str
    body_offset: int


@dataclasses.dataclass
class Frame:
    stream: str
    smoothed: bool
    session_id: int
    sequence: int
    source_frame: int
    capture_time_ns: int
    receive_time_ns: int
    publish_time_ns: int
    metadata_version: int
    positions_mm: np.ndarray  # (markers, 3) float64; NaN = no estimate
    states: np.ndarray  # (markers,) uint8, values of MarkerState
    sd_mm: Optional[np.ndarray]  # (markers,) float32 1-sigma, or None without an sd block
    predictors: np.ndarray = dataclasses.field(  # (markers,) uint8, PREDICTOR_* bits
        default_factory=lambda: np.zeros(0, dtype=np.uint8))

    @property
    def marker_count(self) -> int:
        return int(self.states.shape[0])


@dataclasses.dataclass
class Metadata:
    stream: str
    session_id: int
    metadata_version: int
    marker_names: list
    units: str
    rate_hz: float
    source: str
    model_state: str
    model_version: int


@dataclasses.dataclass
class EndOfStream:
    stream: str
    session_id: int
    frame_count: int
    last_source_frame: int


@dataclasses.dataclass
class Status:
    stream: str  # "" = the daemon as a whole
    session_id: int
    time_ns: int
    message: str
    details: dict


@dataclasses.dataclass
class Control:
    stream: str
    request: str
    args: dict


Message = Union[Frame, Metadata, EndOfStream, Status, Control]


def body_offset_for(stream_bytes: int) -> int:
    unaligned = FIXED_HEADER_BYTES + stream_bytes
    return (unaligned + BODY_ALIGNMENT - 1) // BODY_ALIGNMENT * BODY_ALIGNMENT


def is_valid_stream_name(name: Union[str, bytes]) -> bool:
    raw = name.encode("utf-8", "surrogatepass") if isinstance(name, str) else bytes(name)
    return 1 <= len(raw) <= MAX_STREAM_NAME_BYTES and all(b in _STREAM_CHARS for b in raw)


def _frame_length(body_offset: int, markers: int, has_sd: bool) -> Tuple[int, int, int]:
    """(states offset, sd offset, total length) of a Frame, offsets from the message start.

    The predictor bytes follow the states directly (states offset + markers)."""
    states = body_offset + FRAME_FIXED_BODY_BYTES + 24 * markers
    predictors_end = states + 2 * markers
    if not has_sd:
        return states, predictors_end, predictors_end
    sd = (predictors_end + 3) // 4 * 4
    return states, sd, sd + 4 * markers


def peek_header(data: bytes, max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES) -> Header:
    """Validates the common header without looking at the body (protocol/README.md §2, §9)."""
    data = memoryview(data).cast("B")
    size = len(data)
    if size > max_message_bytes:
        raise DecodeError("too_large", f"{size} bytes > {max_message_bytes}")
    if size < FIXED_HEADER_BYTES:
        raise DecodeError("too_short", f"{size} bytes")
    if bytes(data[0:4]) != MAGIC:
        raise DecodeError("bad_magic")
    version, type_byte, flags, total_length, name_length = struct.unpack_from("<HBBIB", data, 4)
    if version != PROTOCOL_VERSION:
        raise DecodeError("unsupported_version", str(version))
    if type_byte not in MessageType._value2member_map_:
        raise DecodeError("unknown_type", str(type_byte))
    message_type = MessageType(type_byte)
    defined = (FRAME_FLAG_HAS_SD | FRAME_FLAG_SMOOTHED) if message_type == MessageType.FRAME else 0
    if flags & ~defined:
        raise DecodeError("bad_flags", hex(flags))
    if total_length > max_message_bytes:
        raise DecodeError("too_large", f"declared {total_length} bytes")
    if total_length != size:
        raise DecodeError("bad_length", f"declared {total_length}, got {size}")
    body_offset = body_offset_for(name_length)
    if body_offset > size:
        raise DecodeError("bad_length", "stream name runs past the end")
    raw_name = bytes(data[FIXED_HEADER_BYTES:FIXED_HEADER_BYTES + name_length])
    empty_ok = name_length == 0 and message_type in (MessageType.STATUS, MessageType.CONTROL)
    if not empty_ok and not is_valid_stream_name(raw_name):
        raise DecodeError("bad_name", repr(raw_name))
    if any(data[FIXED_HEADER_BYTES + name_length:body_offset]):
        raise DecodeError("bad_padding", "after the stream name")
    return Header(version, message_type, flags, total_length, raw_name.decode("ascii"), body_offset)


def _decode_frame(data: memoryview, header: Header) -> Frame:
    b = header.body_offset
    if header.total_length < b + FRAME_FIXED_BODY_BYTES:
        raise DecodeError("too_short", "frame body")
    (session_id, sequence, source_frame, capture, receive, publish, metadata_version,
     markers) = struct.unpack_from("<QQqqqqII", data, b)
    has_sd = bool(header.flags & FRAME_FLAG_HAS_SD)
    if has_sd and markers == 0:
        raise DecodeError("bad_flags", "has_sd with no markers")
    states_offset, sd_offset, total = _frame_length(b, markers, has_sd)
    if total != header.total_length:
        raise DecodeError("marker_count_mismatch", f"{markers} markers need {total} bytes")
    states = np.frombuffer(data, dtype=np.uint8, count=markers, offset=states_offset).copy()
    if markers and int(states.max()) > _MAX_MARKER_STATE:
        raise DecodeError("bad_state", str(int(states.max())))
    predictors = np.frombuffer(data, dtype=np.uint8, count=markers,
                               offset=states_offset + markers).copy()
    if markers and int(np.bitwise_or.reduce(predictors)) & ~PREDICTOR_BITS_DEFINED:
        raise DecodeError("bad_predictor", hex(int(np.bitwise_or.reduce(predictors))))
    if any(data[states_offset + 2 * markers:sd_offset]):
        raise DecodeError("bad_padding", "before the sd block")
    positions = np.frombuffer(data, dtype="<f8", count=3 * markers,
                              offset=b + FRAME_FIXED_BODY_BYTES)
    positions = positions.astype(np.float64).reshape(markers, 3)
    sd = None
    if has_sd:
        sd = np.frombuffer(data, dtype="<f4", count=markers, offset=sd_offset).astype(np.float32)
    return Frame(header.stream, bool(header.flags & FRAME_FLAG_SMOOTHED), session_id, sequence,
                 source_frame, capture, receive, publish, metadata_version, positions, states, sd,
                 predictors)


def _decode_end_of_stream(data: memoryview, header: Header) -> EndOfStream:
    expected = header.body_offset + END_OF_STREAM_BODY_BYTES
    if header.total_length < expected:
        raise DecodeError("too_short", "end-of-stream body")
    if header.total_length > expected:
        raise DecodeError("bad_length", "end-of-stream body")
    session_id, frame_count, last = struct.unpack_from("<QQq", data, header.body_offset)
    return EndOfStream(header.stream, session_id, frame_count, last)


def _exceeds_depth(text: bytes, max_depth: int) -> bool:
    depth = 0
    in_string = escaped = False
    for c in text:
        if in_string:
            if escaped:
                escaped = False
            elif c == 0x5C:  # backslash
                escaped = True
            elif c == 0x22:  # quote
                in_string = False
        elif c == 0x22:
            in_string = True
        elif c in (0x5B, 0x7B):  # [ {
            depth += 1
            if depth > max_depth:
                return True
        elif c in (0x5D, 0x7D) and depth > 0:  # ] }
            depth -= 1
    return False


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError("number out of range")
    return value


def _check_strings(value: Any) -> None:
    """Lone surrogate escapes (\\ud800) are not valid Unicode text."""
    if isinstance(value, str):
        value.encode("utf-8")
    elif isinstance(value, list):
        for item in value:
            _check_strings(item)
    elif isinstance(value, dict):
        for key, item in value.items():
            key.encode("utf-8")
            _check_strings(item)


def _parse_json_body(data: memoryview, header: Header, max_json_body_bytes: int) -> dict:
    body = bytes(data[header.body_offset:])
    if len(body) > max_json_body_bytes:
        raise DecodeError("too_large", "JSON body")
    if _exceeds_depth(body, MAX_JSON_DEPTH):
        raise DecodeError("bad_json", "nested too deeply")
    if body.startswith(b"\xef\xbb\xbf"):
        body = body[3:]
    try:
        value = json.loads(body.decode("utf-8"), parse_constant=_reject_constant,
                           parse_float=_finite_float)
        _check_strings(value)
    except (UnicodeError, ValueError, RecursionError) as error:
        raise DecodeError("bad_json", str(error)) from None
    if not isinstance(value, dict):
        raise DecodeError("bad_json", "body is not an object")
    return value


_MISSING = object()


def _field(obj: dict, key: str, required: bool, check, default=_MISSING):
    """obj[key] when present and check(value) holds; default when absent and optional."""
    if key not in obj:
        if required:
            raise DecodeError("bad_field", f"missing {key}")
        return default
    value = obj[key]
    if not check(value):
        raise DecodeError("bad_field", f"{key} = {value!r}")
    return value


def _uint(max_value: int):
    return lambda v: type(v) is int and 0 <= v <= max_value


def _is_int64(v) -> bool:
    return type(v) is int and _I64_MIN <= v <= _I64_MAX


def _is_rate(v) -> bool:
    return type(v) in (int, float) and math.isfinite(v) and v > 0


def _is_str(v) -> bool:
    return isinstance(v, str)


def _is_object(v) -> bool:
    return isinstance(v, dict)


def _is_marker_name(name) -> bool:
    if not isinstance(name, str) or not name:
        return False
    if len(name.encode("utf-8")) > MAX_MARKER_NAME_BYTES:
        return False
    return not any(ord(c) < 0x20 or ord(c) == 0x7F for c in name)


def _decode_metadata(body: dict, header: Header) -> Metadata:
    session_id = _field(body, "session_id", False, _uint(_U64_MAX), 0)
    metadata_version = _field(body, "metadata_version", True, _uint(_U32_MAX))
    units = _field(body, "units", True, lambda v: v == WIRE_LENGTH_UNIT)
    rate_hz = float(_field(body, "rate_hz", True, _is_rate))
    source = _field(body, "source", False, _is_str, "")
    names = _field(body, "marker_names", True, lambda v: isinstance(v, list))
    if not all(_is_marker_name(n) for n in names) or len(set(names)) != len(names):
        raise DecodeError("bad_field", "marker_names")
    model = _field(body, "model", False, _is_object, {})
    model_state = _field(model, "state", False, lambda v: v in _MODEL_STATES, "none")
    model_version = _field(model, "version", False, _uint(_U32_MAX), 0)
    return Metadata(header.stream, session_id, metadata_version, list(names), units, rate_hz,
                    source, model_state, model_version)


def _decode_status(body: dict, header: Header) -> Status:
    session_id = _field(body, "session_id", False, _uint(_U64_MAX), 0)
    time_ns = _field(body, "time_ns", True, _is_int64)
    message = _field(body, "message", False, _is_str, "")
    details = _field(body, "details", False, _is_object, {})
    return Status(header.stream, session_id, time_ns, message, details)


def _decode_control(body: dict, header: Header) -> Control:
    request = _field(body, "request", True, lambda v: v in _CONTROL_REQUESTS)
    args = _field(body, "args", False, _is_object, {})
    return Control(header.stream, request, args)


def decode(data: bytes, max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES,
           max_json_body_bytes: int = DEFAULT_MAX_JSON_BODY_BYTES) -> Message:
    """Decodes one message; raises DecodeError (never anything else) on invalid bytes."""
    view = memoryview(data).cast("B")
    header = peek_header(view, max_message_bytes)
    if header.type == MessageType.FRAME:
        return _decode_frame(view, header)
    if header.type == MessageType.END_OF_STREAM:
        return _decode_end_of_stream(view, header)
    body = _parse_json_body(view, header, max_json_body_bytes)
    if header.type == MessageType.METADATA:
        return _decode_metadata(body, header)
    if header.type == MessageType.STATUS:
        return _decode_status(body, header)
    return _decode_control(body, header)


def topic(stream: str, kind: str) -> str:
    """'<stream>/<kind>' for kind in TOPIC_KINDS, or '$daemon/status' for 'daemon_status'."""
    if kind == "daemon_status":
        return DAEMON_STATUS_TOPIC
    if kind not in TOPIC_KINDS:
        raise ValueError(f"unknown topic kind {kind!r}")
    if not is_valid_stream_name(stream):
        raise ValueError(f"invalid stream name {stream!r}")
    return f"{stream}/{kind}"


def parse_topic(text: str) -> Optional[Tuple[str, str]]:
    """(stream, kind) of a topic; ('', 'daemon_status') for $daemon/status; None if invalid."""
    if text == DAEMON_STATUS_TOPIC:
        return "", "daemon_status"
    stream, slash, kind = text.partition("/")
    if not slash or kind not in TOPIC_KINDS or not is_valid_stream_name(stream):
        return None
    return stream, kind


def publish_kind(message: Message) -> Optional[str]:
    """The topic kind the daemon publishes a message under (None for Control)."""
    if isinstance(message, Frame):
        return "smoothed" if message.smoothed else "live"
    if isinstance(message, Metadata):
        return "meta"
    if isinstance(message, EndOfStream):
        return "eos"
    if isinstance(message, Status):
        return "status" if message.stream else "daemon_status"
    return None


def read_curve_key(path: str) -> str:
    """The one Z85 key of a `markerfill keygen` file (NAME.key or NAME.pub; # lines ignored)."""
    with open(path, encoding="ascii") as f:
        keys = [line.strip() for line in f if line.strip() and not line.lstrip().startswith("#")]
    if len(keys) != 1 or len(keys[0]) != 40:
        raise ValueError(f"{path}: expected one 40-character Z85 CURVE key")
    return keys[0]


def apply_curve_client(socket, curve_server_key_file: Optional[str] = None,
                       curve_key_file: Optional[str] = None) -> None:
    """Makes a pyzmq socket a CURVE client of markerfilld (before connect), as the C++ clients'
    --curve-server DAEMON.pub --curve-key OWN.key; nothing when both are None."""
    if not (curve_server_key_file or curve_key_file):
        return
    if not (curve_server_key_file and curve_key_file):
        raise ValueError("curve_server_key_file and curve_key_file go together")
    import zmq
    secret = read_curve_key(curve_key_file).encode("ascii")
    socket.curve_serverkey = read_curve_key(curve_server_key_file).encode("ascii")
    socket.curve_secretkey = secret
    socket.curve_publickey = zmq.curve_public(secret)


def subscribe(endpoint: str, stream: str, kinds: Iterable[str] = ("live",), *,
              context=None, timeout_ms: Optional[int] = None,
              strict: bool = False, curve_server_key_file: Optional[str] = None,
              curve_key_file: Optional[str] = None) -> Iterator[Tuple[str, Message]]:
    """Yields (topic, message) from a markerfilld PUB endpoint.

    kinds: any of TOPIC_KINDS, or 'daemon_status' for $daemon/status. Undecodable messages and
    messages whose topic disagrees with their payload are skipped, or raise DecodeError when
    strict. With timeout_ms the generator ends after that long without a message.
    curve_server_key_file (the daemon's NAME.pub) and curve_key_file (our NAME.key) connect
    with CURVE, as the C++ clients' --curve-server / --curve-key.
    """
    import zmq  # only subscribing needs pyzmq

    ctx = context if context is not None else zmq.Context.instance()
    socket = ctx.socket(zmq.SUB)
    try:
        apply_curve_client(socket, curve_server_key_file, curve_key_file)
        # Queue a burst here rather than in the daemon, whose per-subscriber pipe is bounded
        # (protocol/README.md §7, delivery policy).
        socket.setsockopt(zmq.RCVHWM, 0)
        socket.setsockopt(zmq.RECONNECT_IVL, 5)  # protocol/README.md §7
        socket.connect(endpoint)
        for kind in kinds:
            socket.setsockopt(zmq.SUBSCRIBE, topic(stream, kind).encode("ascii"))
        while True:
            if timeout_ms is not None and not socket.poll(timeout_ms, zmq.POLLIN):
                return
            parts = socket.recv_multipart()
            try:
                if len(parts) != 2:
                    raise DecodeError("bad_length", f"{len(parts)} message parts, expected 2")
                topic_text = parts[0].decode("ascii", "replace")
                message = decode(parts[1])
                parsed = parse_topic(topic_text)
                if parsed is None or parsed != (message.stream, publish_kind(message)):
                    raise DecodeError("bad_name", f"topic {topic_text!r} disagrees with payload")
            except DecodeError:
                if strict:
                    raise
                continue
            yield topic_text, message
    finally:
        socket.close(linger=0)


@dataclasses.dataclass
class SessionChange:
    """A daemon session change seen on one frame topic (the daemon restarted)."""
    from_session: int
    to_session: int
    smoothed: bool
    first_sequence: int       # of the new session: its frames 0 .. first - 1 never arrived
    last_source_frame: int    # producer frame of the last frame of the old session received
    first_source_frame: int   # and of the first frame of the new session
    lost: int                 # what the change cost


class LossCounter:
    """Frames lost on the way to one subscriber, per frame topic (live and smoothed each count
    0, 1, 2, ...), from the first frame seen. A new session_id (a daemon restart: sequences
    start at 0 again) costs the new session's first sequence, or the producer's source frames
    skipped across the change when that is more (protocol/README.md §12)."""

    def __init__(self) -> None:
        self.frames_lost = 0
        self.session_changes: list = []
        self._tracks: dict = {}  # smoothed -> (session, next sequence, last source frame)

    def observe(self, frame: Frame) -> Optional[SessionChange]:
        """Counts one frame; returns the SessionChange it revealed, if any."""
        track = self._tracks.get(frame.smoothed)
        self._tracks[frame.smoothed] = (frame.session_id, frame.sequence + 1, frame.source_frame)
        if track is None:
            return None
        session, expected, last_source = track
        if frame.session_id != session:
            lost = frame.sequence
            if frame.source_frame > last_source + 1:  # not when a looping producer restarted
                lost = max(lost, frame.source_frame - last_source - 1)
            change = SessionChange(session, frame.session_id, frame.smoothed, frame.sequence,
                                   last_source, frame.source_frame, lost)
            self.session_changes.append(change)
            self.frames_lost += lost
            return change
        if frame.sequence > expected:
            self.frames_lost += frame.sequence - expected
        return None


def format_frame(topic_text: str, frame: Frame) -> str:
    counts = np.bincount(frame.states, minlength=len(MarkerState))
    summary = " ".join(f"{MarkerState(i).name.lower()}={int(n)}" for i, n in enumerate(counts) if n)
    line = (f"{topic_text} seq={frame.sequence} src={frame.source_frame} "
            f"markers={frame.marker_count} {summary}")
    if frame.publish_time_ns and frame.capture_time_ns:
        line += f" latency_ms={(frame.publish_time_ns - frame.capture_time_ns) / 1e6:.3f}"
    if frame.sd_mm is not None and np.isfinite(frame.sd_mm).any():
        line += f" max_sd_mm={float(np.nanmax(frame.sd_mm)):.3f}"
    return line


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description="Print frames published by markerfilld.")
    parser.add_argument("endpoint", help="daemon PUB endpoint, e.g. tcp://localhost:5556")
    parser.add_argument("stream", help="stream name")
    parser.add_argument("--kinds", default="live,meta,eos",
                        help="comma-separated topic kinds (live,smoothed,meta,status,eos,"
                             "daemon_status); default live,meta,eos")
    parser.add_argument("--count", type=int, default=0, help="stop after this many frames")
    parser.add_argument("--timeout-ms", type=int, default=None,
                        help="stop after this long without a message")
    parser.add_argument("--curve-server", default=None,
                        help="CURVE: the daemon's public key file (NAME.pub)")
    parser.add_argument("--curve-key", default=None, help="CURVE: our secret key file (NAME.key)")
    args = parser.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    try:
        for k in kinds:
            topic(args.stream, k)
    except ValueError as error:
        parser.error(str(error))

    frames = 0
    losses = LossCounter()
    try:
        for topic_text, message in subscribe(args.endpoint, args.stream, kinds,
                                             timeout_ms=args.timeout_ms,
                                             curve_server_key_file=args.curve_server,
                                             curve_key_file=args.curve_key):
            if isinstance(message, Frame):
                change = losses.observe(message)
                if change is not None:
                    print(f"# daemon session changed {change.from_session:016x} -> "
                          f"{change.to_session:016x} (restarted): {change.lost} frames lost",
                          file=sys.stderr, flush=True)
                print(format_frame(topic_text, message), flush=True)
                frames += 1
                if args.count and frames >= args.count:
                    break
            elif isinstance(message, Metadata):
                print(f"{topic_text} v{message.metadata_version} "
                      f"{len(message.marker_names)} markers @ {message.rate_hz:g} Hz "
                      f"model={message.model_state}/{message.model_version} "
                      f"names={','.join(message.marker_names)}", flush=True)
            elif isinstance(message, EndOfStream):
                print(f"{topic_text} frames={message.frame_count} "
                      f"last_source_frame={message.last_source_frame}", flush=True)
                break
            else:
                print(f"{topic_text} {message}", flush=True)
    except KeyboardInterrupt:
        pass
    if losses.frames_lost:
        print(f"# {losses.frames_lost} frames lost ({len(losses.session_changes)} daemon "
              f"session changes)", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
