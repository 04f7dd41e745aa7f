#!/usr/bin/env python3
"""The real markerfilld with the Python client (clients/python/markerfill_client.py).

usage: daemon_python_test.py MARKERFILLD CLIENT_DIR

Starts the daemon on ephemeral loopback ports, pushes a synthetic stream with gaps (encoded
here with struct, per protocol/README.md), and decodes the live and smoothed topics with the
client. Every receive has a timeout; the daemon is killed if it outlives the test.
"""

import json
import math
import re
import signal
import struct
import subprocess
import sys
import time
import unittest

import numpy as np
import zmq

MARKERFILLD = sys.argv[1] if len(sys.argv) > 1 else "markerfilld"
sys.path.insert(0, sys.argv[2] if len(sys.argv) > 2 else "clients/python")
import markerfill_client as mc  # noqa: E402

STREAM = "pyclient"
MARKERS = 6
FRAMES = 300
RATE_HZ = 100.0
WARMUP = 80
LAG = 10


def header(msg_type: int, stream: str, body_len: int, flags: int = 0) -> bytes:
    name = stream.encode("ascii")
    body_offset = (13 + len(name) + 7) // 8 * 8
    total = body_offset + body_len
    head = (b"MKFL" + struct.pack("<HBBIB", mc.PROTOCOL_VERSION, msg_type, flags, total, len(name))
            + name)
    return head + b"\0" * (body_offset - len(head))


def encode_metadata(names) -> bytes:
    body = json.dumps({"marker_names": names, "metadata_version": 1, "rate_hz": RATE_HZ,
                       "units": "mm", "source": "python test"},
                      sort_keys=True, separators=(",", ":")).encode()
    return header(2, STREAM, len(body)) + body


def encode_frame(sequence: int, positions: np.ndarray) -> bytes:
    n = positions.shape[0]
    body = struct.pack("<QQqqqqII", 0, sequence, sequence, 0, 0, 0, 1, n)
    body += positions.astype("<f8").tobytes() + bytes(2 * n)  # states unset, no predictors
    return header(1, STREAM, len(body)) + body


def encode_eos(frames: int) -> bytes:
    return header(3, STREAM, 24) + struct.pack("<QQq", 0, frames, frames - 1)


def synthetic(t: int) -> np.ndarray:
    phase = 2 * math.pi * t / 150.0
    base = np.array([200 * math.cos(phase), 200 * math.sin(phase), 1000 + 50 * math.sin(2 * phase)])
    offsets = np.array([[30.0 * k, -20.0 * k, 10.0 * (k % 3)] for k in range(MARKERS)])
    positions = base + offsets
    if 120 <= t < 140:
        positions[2] = np.nan  # a gap after warm-up
    if 200 <= t < 205:
        positions[4] = np.nan
    return positions


class DaemonWithPythonClient(unittest.TestCase):
    def setUp(self):
        self.daemon = subprocess.Popen(
            [MARKERFILLD, "--input", "tcp://127.0.0.1:*", "--output", "tcp://127.0.0.1:*",
             "--lag", str(LAG), "--warmup", str(WARMUP),
             "--status-interval-ms", "60000"],
            stderr=subprocess.PIPE, text=True)
        first = self.daemon.stderr.readline()
        match = re.search(r"listening input=(\S+) output=(\S+)", first)
        self.assertIsNotNone(match, first)
        self.input, self.output = match.group(1), match.group(2)
        self.context = zmq.Context()

    def tearDown(self):
        if self.daemon.poll() is None:
            self.daemon.kill()
        self.daemon.wait(timeout=5)
        self.daemon.stderr.close()
        self.context.destroy(linger=0)

    def test_live_and_smoothed_frames_decode(self):
        sub = self.context.socket(zmq.SUB)
        for kind in ("live", "smoothed", "meta", "eos"):
            sub.setsockopt(zmq.SUBSCRIBE, mc.topic(STREAM, kind).encode())
        sub.setsockopt(zmq.SUBSCRIBE, mc.DAEMON_STATUS_TOPIC.encode())
        sub.connect(self.output)
        # The daemon answers a $daemon/status subscription at once: then ours are all in place.
        deadline = time.monotonic() + 5
        connected = False
        while not connected and time.monotonic() < deadline:
            if sub.poll(200, zmq.POLLIN):
                connected = sub.recv_multipart()[0] == mc.DAEMON_STATUS_TOPIC.encode()
        self.assertTrue(connected)

        push = self.context.socket(zmq.PUSH)
        push.setsockopt(zmq.SNDTIMEO, 5000)
        push.connect(self.input)
        names = [f"M{k}" for k in range(MARKERS)]
        push.send(encode_metadata(names))
        truth = [synthetic(t) for t in range(FRAMES)]
        for t in range(FRAMES):
            push.send(encode_frame(t, truth[t]))
        push.send(encode_eos(FRAMES))

        live, smoothed, metadata, eos = [], [], [], None
        while eos is None:
            self.assertTrue(sub.poll(5000, zmq.POLLIN), "timed out waiting for the daemon")
            topic_bytes, payload = sub.recv_multipart()
            topic_text = topic_bytes.decode()
            message = mc.decode(payload)
            self.assertEqual(mc.parse_topic(topic_text), (message.stream, mc.publish_kind(message)))
            if isinstance(message, mc.Frame):
                (smoothed if message.smoothed else live).append(message)
            elif isinstance(message, mc.Metadata):
                metadata.append(message)
            elif isinstance(message, mc.EndOfStream):
                eos = message

        self.assertEqual(eos.frame_count, FRAMES)
        self.assertTrue(metadata)
        self.assertEqual(list(metadata[0].marker_names), names)
        self.assertEqual([f.sequence for f in live], list(range(FRAMES)))
        self.assertEqual([f.sequence for f in smoothed], list(range(FRAMES)))
        for kind, frames, filled_state in ((False, live, mc.MarkerState.FILLED_LIVE),
                                           (True, smoothed, mc.MarkerState.FILLED_SMOOTHED)):
            for f in frames:
                self.assertEqual(f.smoothed, kind)
                self.assertEqual(f.positions_mm.shape, (MARKERS, 3))
                observed = np.isfinite(truth[f.sequence]).all(axis=1)
                np.testing.assert_array_equal(f.positions_mm[observed], truth[f.sequence][observed])
                self.assertTrue((f.states[observed] == mc.MarkerState.OBSERVED).all())
                self.assertTrue((f.predictors[observed] == 0).all())
                if f.sequence >= WARMUP:
                    # After warm-up every gap is filled, close to the (rigid) truth.
                    gaps = ~observed
                    self.assertTrue((f.states[gaps] == filled_state).all(), f.states)
                    self.assertTrue(np.isfinite(f.positions_mm[gaps]).all())
                    self.assertTrue(np.isfinite(f.sd_mm[gaps]).all())
                    # Every estimate names its predictors (protocol version 2).
                    self.assertTrue((f.predictors[gaps] != 0).all(), f.predictors)
        # Smoothed gap estimates of a rigid body in a 3-D subspace are good to a few mm.
        t = 130
        full = synthetic(0)  # any frame: marker 2's offset from marker 0 is fixed
        estimate = smoothed[t].positions_mm[2] - smoothed[t].positions_mm[0]
        np.testing.assert_allclose(estimate, full[2] - full[0], atol=5.0)

        self.daemon.send_signal(signal.SIGTERM)
        start = time.monotonic()
        code = self.daemon.wait(timeout=3)
        self.assertEqual(code, 0)
        self.assertLess(time.monotonic() - start, 1.0)
        sub.close(linger=0)
        push.close(linger=0)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
