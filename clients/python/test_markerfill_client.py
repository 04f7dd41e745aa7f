"""Unit tests for markerfill_client.py (plain unittest).

Golden bytes come from the C++ encoder: ctest runs tests/protocol/python_fixture_writer.cpp
into a directory and passes it in MARKERFILL_PROTOCOL_FIXTURE_DIR. Without that variable the
fixture tests are skipped (they fail instead when MARKERFILL_REQUIRE_FIXTURES=1).

    python3 -m unittest -v test_markerfill_client
"""

import json
import os
import pathlib
import struct
import threading
import time
import unittest

import numpy as np

import markerfill_client as mc

HERE = pathlib.Path(__file__).resolve().parent
EXAMPLE_HEX = HERE.parent.parent / "tests" / "protocol" / "data" / "example_frame.hex"
FIXTURE_DIR = os.environ.get("MARKERFILL_PROTOCOL_FIXTURE_DIR")
REQUIRE_FIXTURES = os.environ.get("MARKERFILL_REQUIRE_FIXTURES") == "1"


def read_hex(path):
    digits = []
    for line in path.read_text().splitlines():
        digits.append(line.split("#", 1)[0])
    return bytes.fromhex(" ".join(digits))


def example_bytes():
    return read_hex(EXAMPLE_HEX)


def json_message(type_byte, stream, body):
    """A message built field by field, independently of the module under test."""
    name = stream.encode("ascii")
    header = bytearray(b"MKFL" + struct.pack("<HBBIB", 2, type_byte, 0, 0, len(name)) + name)
    while len(header) % 8:
        header.append(0)
    data = header + body.encode("utf-8") if isinstance(body, str) else header + body
    struct.pack_into("<I", data, 8, len(data))
    return bytes(data)


def expected_error(data, code):
    try:
        mc.decode(data)
    except mc.DecodeError as error:
        return error.code == code, error.code
    return False, "decoded"


class ExampleFrameTest(unittest.TestCase):
    """The worked example of protocol/README.md §8, values checked by hand."""

    def test_decodes_documented_values(self):
        frame = mc.decode(example_bytes())
        self.assertIsInstance(frame, mc.Frame)
        self.assertEqual(frame.stream, "walk")
        self.assertFalse(frame.smoothed)
        self.assertEqual(frame.session_id, 0x0123456789ABCDEF)
        self.assertEqual(frame.sequence, 42)
        self.assertEqual(frame.source_frame, 1234)
        self.assertEqual(frame.capture_time_ns, 1_000_000_000)
        self.assertEqual(frame.receive_time_ns - frame.capture_time_ns, 250_000)
        self.assertEqual(frame.publish_time_ns - frame.capture_time_ns, 500_000)
        self.assertEqual(frame.metadata_version, 1)
        self.assertEqual(frame.marker_count, 3)
        self.assertEqual(frame.positions_mm.shape, (3, 3))
        self.assertEqual(frame.positions_mm.dtype, np.float64)
        np.testing.assert_array_equal(frame.positions_mm[0], [100.0, -250.5, 1200.0])
        np.testing.assert_array_equal(frame.positions_mm[1], [102.25, -240.0, 1190.5])
        self.assertTrue(np.isnan(frame.positions_mm[2]).all())
        self.assertEqual(list(frame.states), [mc.MarkerState.OBSERVED, mc.MarkerState.FILLED_LIVE,
                                              mc.MarkerState.UNFILLABLE])
        self.assertEqual(frame.sd_mm.dtype, np.float32)
        self.assertEqual(frame.sd_mm[1], np.float32(1.5))
        self.assertTrue(np.isnan(frame.sd_mm[0]) and np.isnan(frame.sd_mm[2]))
        self.assertEqual(frame.predictors.tolist(),
                         [0, mc.PREDICTOR_SUBSPACE | mc.PREDICTOR_RELATIONAL, 0])
        self.assertEqual(mc.publish_kind(frame), "live")

    def test_header(self):
        header = mc.peek_header(example_bytes())
        self.assertEqual(header.type, mc.MessageType.FRAME)
        self.assertEqual(header.flags, mc.FRAME_FLAG_HAS_SD)
        self.assertEqual(header.total_length, 172)
        self.assertEqual(header.version, 2)
        self.assertEqual(header.body_offset, 24)

    def test_every_truncation_is_rejected(self):
        data = example_bytes()
        for length in range(len(data)):
            ok, got = expected_error(data[:length], "too_short" if length < 13 else "bad_length")
            self.assertTrue(ok, f"length {length}: {got}")

    def test_marker_count_and_flags_are_checked(self):
        data = bytearray(example_bytes())
        for count in (0, 1, 2, 4, 2**32 - 1):
            mutated = bytearray(data)
            struct.pack_into("<I", mutated, 76, count)
            want = "bad_flags" if count == 0 else "marker_count_mismatch"
            ok, got = expected_error(bytes(mutated), want)
            self.assertTrue(ok, f"count {count}: {got}")
        mutated = bytearray(data)
        mutated[7] = 0
        self.assertTrue(expected_error(bytes(mutated), "marker_count_mismatch")[0])
        mutated[7] = 0x04
        self.assertTrue(expected_error(bytes(mutated), "bad_flags")[0])

    def test_predictor_bits_are_checked(self):
        data = example_bytes()
        for value in range(256):
            mutated = bytearray(data)
            mutated[157] = value
            if value <= mc.PREDICTOR_BITS_DEFINED:
                self.assertEqual(mc.decode(bytes(mutated)).predictors[2], value)
            else:
                ok, got = expected_error(bytes(mutated), "bad_predictor")
                self.assertTrue(ok, f"predictor {value}: {got}")

    def test_oversize(self):
        data = example_bytes()
        with self.assertRaises(mc.DecodeError) as caught:
            mc.decode(data, max_message_bytes=len(data) - 1)
        self.assertEqual(caught.exception.code, "too_large")
        self.assertIsInstance(mc.decode(data, max_message_bytes=len(data)), mc.Frame)


def _frame(session, sequence, source, smoothed=False):
    return mc.Frame("walk", smoothed, session, sequence, source, 0, 0, 0, 1,
                    np.zeros((1, 3)), np.zeros(1, dtype=np.uint8), None)


class LossCounterTest(unittest.TestCase):
    def test_gaps_per_topic_and_a_session_change(self):
        losses = mc.LossCounter()
        for sequence, source in [(0, 1), (1, 2), (3, 4)]:  # 2 missing
            self.assertIsNone(losses.observe(_frame(7, sequence, source)))
        self.assertIsNone(losses.observe(_frame(7, 0, 1, smoothed=True)))  # its own count
        self.assertEqual(losses.frames_lost, 1)
        # A restart: the new session starts at 0; the producer went on from 4 to 9.
        change = losses.observe(_frame(8, 0, 9))
        self.assertEqual((change.from_session, change.to_session, change.first_sequence), (7, 8, 0))
        self.assertEqual((change.last_source_frame, change.first_source_frame, change.lost),
                         (4, 9, 4))
        self.assertEqual(losses.frames_lost, 5)
        # The first sequence counts when it is more than the source gap (a late join).
        change = losses.observe(_frame(9, 12, 10))
        self.assertEqual(change.lost, 12)
        # A looping producer's source frames restart: only the sequence counts.
        change = losses.observe(_frame(10, 0, 1))
        self.assertEqual(change.lost, 0)
        self.assertEqual(len(losses.session_changes), 3)
        self.assertEqual(losses.frames_lost, 17)


class RandomBytesTest(unittest.TestCase):
    def test_garbage_and_flips_raise_only_decode_error(self):
        rng = np.random.default_rng(1)
        base = example_bytes()
        accepted = 0
        for trial in range(3000):
            if trial % 2:
                size = int(rng.integers(0, 300))
                data = rng.integers(0, 256, size=size, dtype=np.uint8).tobytes()
            else:
                mutated = bytearray(base)
                for _ in range(int(rng.integers(1, 4))):
                    mutated[int(rng.integers(0, len(base)))] ^= int(rng.integers(1, 256))
                data = bytes(mutated)
            try:
                mc.decode(data)
                accepted += 1
            except mc.DecodeError:
                pass
        self.assertGreater(accepted, 0)  # flips inside positions stay valid


class JsonBodyTest(unittest.TestCase):
    def test_minimal_metadata(self):
        data = json_message(2, "cam.1", '{"metadata_version":3,"marker_names":["a","b"],'
                                        '"units":"mm","rate_hz":120}')
        meta = mc.decode(data)
        self.assertEqual((meta.stream, meta.metadata_version, meta.marker_names, meta.rate_hz),
                         ("cam.1", 3, ["a", "b"], 120.0))
        self.assertEqual((meta.session_id, meta.source, meta.model_state, meta.model_version),
                         (0, "", "none", 0))

    def test_bad_json_and_bad_fields(self):
        cases = [
            ('{"time_ns":', 4, "bad_json"),
            ("[]", 4, "bad_json"),
            ('{"time_ns":NaN}', 4, "bad_json"),
            ('{"time_ns":1e400}', 4, "bad_json"),
            ('{"time_ns":1,"message":"\\ud800"}', 4, "bad_json"),
            (b'{"time_ns":1,"message":"\xff"}', 4, "bad_json"),
            ("[" * 100000 + "]" * 100000, 4, "bad_json"),
            ('{"time_ns":1.5}', 4, "bad_field"),
            ('{"time_ns":true}', 4, "bad_field"),
            ('{"time_ns":1,"details":[]}', 4, "bad_field"),
            ('{"request":"reboot"}', 5, "bad_field"),
            ('{"metadata_version":1,"marker_names":["a"],"units":"m","rate_hz":1}', 2, "bad_field"),
            ('{"metadata_version":1,"marker_names":["a","a"],"units":"mm","rate_hz":1}', 2,
             "bad_field"),
            ('{"metadata_version":1,"marker_names":["a"],"units":"mm","rate_hz":0}', 2,
             "bad_field"),
        ]
        for body, type_byte, code in cases:
            ok, got = expected_error(json_message(type_byte, "s", body), code)
            self.assertTrue(ok, f"{str(body)[:60]}: expected {code}, got {got}")

    def test_empty_stream_only_for_status_and_control(self):
        status = mc.decode(json_message(4, "", '{"time_ns":5}'))
        self.assertEqual((status.stream, status.time_ns, status.details), ("", 5, {}))
        self.assertEqual(mc.publish_kind(status), "daemon_status")
        ok, got = expected_error(json_message(2, "", '{"metadata_version":1,"marker_names":[],'
                                                     '"units":"mm","rate_hz":1}'), "bad_name")
        self.assertTrue(ok, got)


class TopicTest(unittest.TestCase):
    def test_round_trip(self):
        for kind in mc.TOPIC_KINDS:
            self.assertEqual(mc.parse_topic(mc.topic("walk_1.a-b", kind)), ("walk_1.a-b", kind))
        self.assertEqual(mc.topic("walk", "live"), "walk/live")
        self.assertEqual(mc.topic("ignored", "daemon_status"), "$daemon/status")
        self.assertEqual(mc.parse_topic("$daemon/status"), ("", "daemon_status"))
        for bad in ("", "walk", "walk/", "walk/Live", "a b/live", "a/b/live", "x" * 65 + "/live"):
            self.assertIsNone(mc.parse_topic(bad), bad)
        with self.assertRaises(ValueError):
            mc.topic("bad/name", "live")


@unittest.skipUnless(FIXTURE_DIR or REQUIRE_FIXTURES, "MARKERFILL_PROTOCOL_FIXTURE_DIR not set")
class CppFixtureTest(unittest.TestCase):
    """Decodes every message the C++ fixture writer produced and compares field by field."""

    @classmethod
    def setUpClass(cls):
        if not FIXTURE_DIR:
            raise AssertionError("MARKERFILL_REQUIRE_FIXTURES=1 but no fixture directory")
        cls.dir = pathlib.Path(FIXTURE_DIR)
        cls.cases = json.loads((cls.dir / "expected.json").read_text())["cases"]

    def test_fixture_set_is_complete(self):
        types = {c.get("type") for c in self.cases}
        self.assertTrue({"frame", "metadata", "end_of_stream", "status", "control"} <= types)
        self.assertGreaterEqual(sum("error" in c for c in self.cases), 10)

    def test_example_frame_matches_the_repository_hex(self):
        self.assertEqual((self.dir / "example_frame.bin").read_bytes(), example_bytes())

    def test_valid_messages(self):
        for case in self.cases:
            if "error" in case:
                continue
            with self.subTest(file=case["file"]):
                message = mc.decode((self.dir / case["file"]).read_bytes())
                fields = case["fields"]
                kind = mc.publish_kind(message)
                self.assertEqual(None if kind is None else mc.topic(message.stream, kind),
                                 case["topic"])
                if case["type"] == "frame":
                    self.check_frame(message, fields)
                else:
                    self.check_plain(message, case["type"], fields)

    def test_invalid_messages_fail_like_cpp(self):
        for case in self.cases:
            if "error" not in case:
                continue
            with self.subTest(file=case["file"]):
                ok, got = expected_error((self.dir / case["file"]).read_bytes(), case["error"])
                self.assertTrue(ok, f"expected {case['error']}, got {got}")

    def check_frame(self, frame, fields):
        self.assertIsInstance(frame, mc.Frame)
        for key in ("stream", "smoothed", "session_id", "sequence", "source_frame",
                    "capture_time_ns", "receive_time_ns", "publish_time_ns", "metadata_version",
                    "marker_count"):
            self.assertEqual(getattr(frame, key), fields[key], key)
        # Bit patterns, so NaN payloads, -0.0, infinities and subnormals are all checked.
        self.assertEqual(frame.positions_mm.shape, (fields["marker_count"], 3))
        self.assertEqual(frame.positions_mm.reshape(-1).view(np.uint64).tolist(),
                         fields["positions_bits"])
        self.assertEqual(frame.states.tolist(), fields["states"])
        self.assertEqual(frame.predictors.tolist(), fields["predictors"])
        self.assertEqual(frame.sd_mm is not None, fields["has_sd"])
        if frame.sd_mm is not None:
            self.assertEqual(frame.sd_mm.view(np.uint32).tolist(), fields["sd_bits"])

    def check_plain(self, message, type_name, fields):
        expected_class = {"metadata": mc.Metadata, "end_of_stream": mc.EndOfStream,
                          "status": mc.Status, "control": mc.Control}[type_name]
        self.assertIsInstance(message, expected_class)
        self.assertEqual(dataclass_dict(message), fields)


def dataclass_dict(message):
    return {f: getattr(message, f) for f in message.__dataclass_fields__}


try:
    import zmq
except ImportError:  # pragma: no cover - Debian's python3-zmq is a listed dependency
    zmq = None


@unittest.skipIf(zmq is None, "pyzmq not installed")
class SubscribeTest(unittest.TestCase):
    def test_receives_matching_topics_and_skips_bad_messages(self):
        context = zmq.Context()
        publisher = context.socket(zmq.PUB)
        endpoint = "inproc://markerfill-client-test"
        publisher.bind(endpoint)
        eos = bytearray(json_message(3, "walk", b"\0" * 24))
        struct.pack_into("<QQq", eos, 24, 7, 10, 99)
        received = []
        done = threading.Event()

        def consume():
            for item in mc.subscribe(endpoint, "walk", ("live", "eos"), context=context,
                                     timeout_ms=5000):
                received.append(item)
                if isinstance(item[1], mc.EndOfStream):
                    break
            done.set()

        thread = threading.Thread(target=consume)
        thread.start()
        deadline = time.monotonic() + 5
        # PUB drops messages until the subscription has propagated: repeat until seen.
        while not done.is_set() and time.monotonic() < deadline:
            publisher.send_multipart([b"walk/live", b"MKFL garbage"])  # undecodable: skipped
            publisher.send_multipart([b"walk/eos", example_bytes()])  # topic mismatch: skipped
            publisher.send_multipart([b"other/live", example_bytes()])  # not subscribed
            publisher.send_multipart([b"walk/live", example_bytes()])
            publisher.send_multipart([b"walk/eos", bytes(eos)])
            time.sleep(0.01)
        thread.join(10)
        publisher.close(linger=0)
        context.term()
        self.assertTrue(done.is_set())
        topics = [t for t, _ in received]
        self.assertEqual(topics[-1], "walk/eos")
        self.assertTrue(all(t in ("walk/live", "walk/eos") for t in topics))
        frames = [m for _, m in received if isinstance(m, mc.Frame)]
        self.assertTrue(all(f.sequence == 42 for f in frames))
        last = received[-1][1]
        self.assertEqual((last.session_id, last.frame_count, last.last_source_frame), (7, 10, 99))


class FormatTest(unittest.TestCase):
    def test_format_frame(self):
        line = mc.format_frame("walk/live", mc.decode(example_bytes()))
        self.assertIn("seq=42", line)
        self.assertIn("observed=1", line)
        self.assertIn("filled_live=1", line)
        self.assertIn("unfillable=1", line)
        self.assertIn("latency_ms=0.500", line)
        self.assertIn("max_sd_mm=1.500", line)


if __name__ == "__main__":
    unittest.main()
