#!/usr/bin/env bash
# Delivery end to end with default daemon settings: markerfill replay at 1 000 Hz (a 50-marker
# 1 000 Hz stream, so the warm-up holds 2 000 frames and the first model releases the smoothed
# ones in a burst) -> markerfilld -> two recorders (live and smoothed). Every frame must reach
# both (record exits 3 on any gap in the sequence numbers), and the end of stream must arrive.
# Usage: e2e_delivery.sh MARKERFILL MARKERFILLD WORKDIR
# Exit 77 (ctest SKIP_RETURN_CODE) when markerfilld has not been built.
set -u
markerfill=$1
markerfilld=$2
work=$3
frames=3000
markers=50
stream=e2e_rig

if [[ -z "$markerfilld" || ! -x "$markerfilld" ]]; then
  echo "SKIP: markerfilld not built ('$markerfilld')"
  exit 77
fi
rm -rf "$work" && mkdir -p "$work" || exit 1
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done
  wait 2>/dev/null
}
trap cleanup EXIT
fail() {
  echo "FAIL: $*"
  for f in daemon record_live record_smoothed replay; do
    echo "--- $f log"; tail -n 20 "$work/$f.log" 2>/dev/null
  done
  exit 1
}

# A rigid 50-marker body turning and translating at 1 000 Hz, with short gaps (deterministic).
python3 - "$work/rig.csv" "$frames" "$markers" <<'PY' || fail "cannot write the input"
import math, random, sys
path, frames, markers = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rng = random.Random(8)
body = [(rng.uniform(-300, 300), rng.uniform(-300, 300), rng.uniform(-200, 200))
        for _ in range(markers)]
gaps = {}
for _ in range(40):
    m, start = rng.randrange(markers), rng.randrange(frames)
    for t in range(start, min(frames, start + rng.randrange(20, 200))):
        gaps.setdefault(t, set()).add(m)
with open(path, "w") as out:
    out.write("frame,time," + ",".join(f"M{m}_{a}" for m in range(markers) for a in "xyz") + "\n")
    for t in range(frames):
        s = t / 1000.0
        angle = 0.8 * math.sin(1.3 * s)
        c, si = math.cos(angle), math.sin(angle)
        row = [str(t + 1), f"{s:.3f}"]
        for m, (x, y, z) in enumerate(body):
            if m in gaps.get(t, ()):
                row += ["NaN"] * 3
                continue
            row += [f"{c * x - si * y + 400 * math.sin(0.7 * s):.4f}",
                    f"{si * x + c * y + 150 * s:.4f}", f"{z + 1000 + 30 * math.sin(2 * s):.4f}"]
        out.write(",".join(row) + "\n")
PY

"$markerfilld" --input 'tcp://127.0.0.1:*' --output 'tcp://127.0.0.1:*' >"$work/daemon.log" 2>&1 &
pids+=($!)
input_ep=""
output_ep=""
for _ in $(seq 1 100); do
  line=$(grep -m1 -o 'listening input=[^ ]* output=[^ ]*' "$work/daemon.log" 2>/dev/null)
  if [[ -n "$line" ]]; then
    input_ep=$(sed 's/.*input=\([^ ]*\).*/\1/' <<<"$line")
    output_ep=$(sed 's/.*output=\([^ ]*\).*/\1/' <<<"$line")
    break
  fi
  sleep 0.1
done
[[ -n "$input_ep" && -n "$output_ep" ]] || fail "no 'listening input=… output=…' line in 10 s"

for topic in live smoothed; do
  timeout 150 "$markerfill" record --from "$output_ep" --stream "$stream" --topic "$topic" \
    --out "$work/recorded_$topic.csv" --timeout-ms 60000 >"$work/record_$topic.log" 2>&1 &
  pids+=($!)
  eval "record_${topic}_pid=$!"
done
sleep 1  # ZeroMQ slow joiner: let both subscriptions reach the daemon

timeout 150 "$markerfill" replay "$work/rig.csv" --to "$input_ep" --stream "$stream" --rate 1000 \
  --status-from "$output_ep" --units mm >"$work/replay.log" 2>&1 || fail "markerfill replay failed"
for topic in live smoothed; do
  pid_var="record_${topic}_pid"
  wait "${!pid_var}"
  rc=$?
  [[ $rc -eq 0 ]] || fail "markerfill record --topic $topic exited $rc"
  rows=$(grep -cv '^#' "$work/recorded_$topic.csv")
  rows=$((rows - 1))  # the header; "# units:" comment lines are not counted
  [[ $rows -eq $frames ]] || fail "$topic: $rows frames recorded, $frames sent"
  grep -q " 0 lost" "$work/record_$topic.log" || fail "$topic: record reports losses"
  grep -q "end of stream" "$work/record_$topic.log" || fail "$topic: no end of stream"
done
cat "$work/replay.log" "$work/record_live.log" "$work/record_smoothed.log"
echo "1 passed, 0 failed"
