"""Progress lines of `markerfill fill` (offline default), `replay` and `record`: drawn when stderr
is a terminal (a pseudo-terminal here), never when it is a pipe, never with -q.

The fill runs on a long trial written here (the bundled recording repeated, with gaps), so it
takes longer than the progress line's delay (Progress::show_after, 0.5 s); replay and record
run a 4.4 s replay through a real markerfilld on loopback.

Usage: progress_tty_test.py MARKERFILL MARKERFILLD RECORDING.c3d WORK_DIR
Exit 77 (ctest SKIP_RETURN_CODE) when markerfilld has not been built.
"""

import os
import re
import select
import shutil
import subprocess
import sys
import threading
import time

markerfill, markerfilld, source, work = sys.argv[1:5]
failures = []


def fail(message):
    print(f"FAIL: {message}")
    failures.append(message)


class Run:
    """A child whose stderr is a pseudo-terminal (tty=True) or a pipe, read on a thread."""

    def __init__(self, args, tty):
        self.output = b""
        if tty:
            master, slave = os.openpty()
            self.process = subprocess.Popen(args, stdin=subprocess.DEVNULL,
                                            stdout=subprocess.DEVNULL, stderr=slave)
            os.close(slave)
            self.fd = master
        else:
            self.process = subprocess.Popen(args, stdin=subprocess.DEVNULL,
                                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            self.fd = self.process.stderr.fileno()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        while True:
            ready, _, _ = select.select([self.fd], [], [], 0.1)
            if not ready:
                if self.process.poll() is not None:
                    # Drain what is left, then stop.
                    ready, _, _ = select.select([self.fd], [], [], 0.2)
                    if not ready:
                        return
                continue
            try:
                chunk = os.read(self.fd, 65536)
            except OSError:  # EIO: the pseudo-terminal's child side is closed
                return
            if not chunk:
                return
            self.output += chunk

    def wait(self, timeout):
        code = self.process.wait(timeout=timeout)
        self.reader.join(timeout=5)
        return code, self.output.decode("utf-8", "replace")


def visible_last_line(text):
    """The last line as a terminal shows it: what follows the last erase of the line."""
    lines = text.replace("\r\n", "\n").rstrip("\n").split("\n")
    return lines[-1].split("\r\x1b[K")[-1] if lines else ""


def has_progress(text, label):
    # A redrawn line: carriage return, the label, then a bar, a count or a step.
    return re.search("\r(\x1b\\[K)?" + re.escape(label) + r"( \[|: )", text) is not None


shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)

# --- fill: a long trial, the offline default -----------------------------------------------
long_csv = os.path.join(work, "long.csv")
source_csv = os.path.join(work, "source.csv")
if subprocess.run([markerfill, "fill", source, source_csv, "-q"]).returncode != 0:
    fail(f"markerfill fill {source} failed")
    sys.exit(1)
with open(source_csv) as f:
    lines = [line.rstrip("\n") for line in f if line.strip()]
header = [line for line in lines if line.startswith("#")]
columns = next(line for line in lines if line.startswith("frame,")).split(",")
rows = [line.split(",") for line in lines if line[0].isdigit()]
position_columns = [i for i, name in enumerate(columns) if name.endswith(("_x", "_y", "_z"))]
with open(long_csv, "w") as out:
    out.write("\n".join(header) + "\n")
    out.write(",".join(columns[i] for i in [0, 1] + position_columns) + "\n")
    frame = 0
    for repeat in range(24):
        for t, row in enumerate(rows):
            values = [row[i] for i in position_columns]
            # A gap of 40 frames in one marker every 300 frames.
            if t % 300 < 40:
                marker = (t // 300 + 7 * repeat) % (len(position_columns) // 3)
                for a in range(3):
                    values[3 * marker + a] = ""
            out.write(f"{frame + 1},{frame / 50:.3f}," + ",".join(values) + "\n")
            frame += 1
filled = os.path.join(work, "filled.csv")

start = time.monotonic()
code, text = Run([markerfill, "fill", long_csv, filled, "--rate", "50"], tty=True).wait(120)
seconds = time.monotonic() - start
print(f"fill on a terminal: exit {code}, {seconds:.1f} s, {len(text)} bytes of stderr")
if code != 0:
    fail(f"fill exited {code}: {text[-500:]}")
elif seconds < 1.0:
    fail(f"the fill took {seconds:.2f} s, too short to show progress; make the trial longer")
elif not has_progress(text, "markerfill fill") or "filling" not in text:
    fail(f"no progress from the offline fill on a terminal: {text!r}")
if not re.match(r"markerfill fill: \d+ frames, .* s$", visible_last_line(text)):
    fail(f"the progress line was not erased before the summary: {text[-300:]!r}")

code, text = Run([markerfill, "fill", long_csv, filled, "--rate", "50"], tty=False).wait(120)
if code != 0 or "\r" in text or "filling" in text:
    fail(f"fill with stderr piped: exit {code}, progress in {text!r}")
code, text = Run([markerfill, "fill", long_csv, filled, "--rate", "50", "-q"], tty=True).wait(120)
if code != 0 or text.strip():
    fail(f"fill -q on a terminal printed {text!r} (exit {code})")

# --- replay and record through markerfilld --------------------------------------------------
if not markerfilld or not os.access(markerfilld, os.X_OK):
    print(f"SKIP (replay / record): markerfilld not built ('{markerfilld}')")
    sys.exit(1 if failures else 77)

daemon_log = open(os.path.join(work, "daemon.log"), "w")
daemon = subprocess.Popen([markerfilld, "--input", "tcp://127.0.0.1:*", "--output",
                           "tcp://127.0.0.1:*"], stdout=daemon_log, stderr=subprocess.STDOUT)
try:
    endpoints = None
    for _ in range(100):
        time.sleep(0.1)
        with open(daemon_log.name) as f:
            m = re.search(r"listening input=(\S+) output=(\S+)", f.read())
        if m:
            endpoints = m.groups()
            break
    if not endpoints:
        fail("markerfilld did not start")
        sys.exit(1)
    inp, outp = endpoints
    c3d = source

    def stream_pair(stream, tty, rate, extra=()):
        record = Run([markerfill, "record", "--from", outp, "--stream", stream, "--out",
                      os.path.join(work, f"{stream}.csv"), *extra], tty=tty)
        time.sleep(0.7)  # the recorder's subscription reaches the daemon
        replay = Run([markerfill, "replay", c3d, "--to", inp, "--status-from", outp,
                      "--stream", stream, "--rate", rate, *extra], tty=tty)
        replay_code, replay_text = replay.wait(60)
        record_code, record_text = record.wait(60)
        return replay_code, replay_text, record_code, record_text

    rc, rt, kc, kt = stream_pair("tty", True, "250")
    print(f"replay on a terminal: exit {rc}; record: exit {kc}")
    if rc != 0 or not has_progress(rt, "markerfill replay") or "/1092 frames)" not in rt:
        fail(f"no replay progress on a terminal (exit {rc}): {rt[-400:]!r}")
    if kc != 0 or not has_progress(kt, "markerfill record") or not re.search(r"record: \d+ frames, ", kt):
        fail(f"no record progress on a terminal (exit {kc}): {kt[-400:]!r}")
    if not visible_last_line(rt).startswith("markerfill replay: 1092 frames "):
        fail(f"the replay's progress line was not erased before its summary: {rt[-300:]!r}")
    if not visible_last_line(kt).startswith("markerfill record: "):
        fail(f"the record's progress line was not erased before its summary: {kt[-300:]!r}")

    rc, rt, kc, kt = stream_pair("piped", False, "1000")
    if rc != 0 or kc != 0 or "\r" in rt or "\r" in kt:
        fail(f"replay / record piped: exits {rc} {kc}, progress in {rt!r} / {kt!r}")
    rc, rt, kc, kt = stream_pair("quiet", True, "1000", ("-q",))
    if rc != 0 or kc != 0 or rt.strip() or kt.strip():
        fail(f"replay / record -q on a terminal: exits {rc} {kc}, printed {rt!r} / {kt!r}")
finally:
    daemon.terminate()
    daemon.wait(timeout=10)

print("FAIL" if failures else "PASS")
sys.exit(1 if failures else 0)
