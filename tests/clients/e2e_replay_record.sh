#!/usr/bin/env bash
# End to end: markerfill replay -> markerfilld -> markerfill record --topic smoothed, compared
# with `markerfill fill --lag L --warmup W` on the same file (the daemon's computation, offline).
# Usage: e2e_replay_record.sh MARKERFILL MARKERFILLD INPUT WORKDIR
# Exit 77 (ctest SKIP_RETURN_CODE) when markerfilld has not been built.
set -u
markerfill=$1
markerfilld=$2
input=$3
work=$4
lag=10
warmup=200
stream=e2e_tennis

if [[ -z "$markerfilld" || ! -x "$markerfilld" ]]; then
  echo "SKIP: markerfilld not built ('$markerfilld'); end-to-end test needs server/markerfilld"
  exit 77
fi
rm -rf "$work" && mkdir -p "$work" || exit 1
daemon_pid=""
record_pid=""
cleanup() {
  [[ -n "$record_pid" ]] && kill "$record_pid" 2>/dev/null
  [[ -n "$daemon_pid" ]] && kill "$daemon_pid" 2>/dev/null
  wait 2>/dev/null
}
trap cleanup EXIT
fail() {
  echo "FAIL: $*"
  echo "--- daemon log"; tail -n 20 "$work/daemon.log" 2>/dev/null
  echo "--- record log"; cat "$work/record.log" 2>/dev/null
  echo "--- replay log"; cat "$work/replay.log" 2>/dev/null
  exit 1
}

# Ephemeral loopback ports; the daemon's first log line says which it bound. Default delivery
# settings: a max-rate replay must lose nothing on the way to a recorder that keeps up.
# Refits are on (the default) in both the daemon and `fill --lag`: they run on a worker thread
# in the daemon; a fit not done at its swap frame is postponed (never_block), and the schedule
# record saves (--schedule-out) lets `fill --lag --model-schedule` reproduce the run exactly.
# One status a minute: every model swap of the run falls between the first status and the
# end-of-stream ones, so the schedule is complete only if a status skips none of them.
"$markerfilld" --input 'tcp://127.0.0.1:*' --output 'tcp://127.0.0.1:*' --lag "$lag" \
  --warmup "$warmup" --status-interval-ms 60000 >"$work/daemon.log" 2>&1 &
daemon_pid=$!
input_ep=""
output_ep=""
for _ in $(seq 1 100); do
  line=$(grep -m1 -o 'listening input=[^ ]* output=[^ ]*' "$work/daemon.log" 2>/dev/null)
  if [[ -n "$line" ]]; then
    input_ep=$(sed 's/.*input=\([^ ]*\).*/\1/' <<<"$line")
    output_ep=$(sed 's/.*output=\([^ ]*\).*/\1/' <<<"$line")
    break
  fi
  kill -0 "$daemon_pid" 2>/dev/null || fail "markerfilld exited"
  sleep 0.1
done
[[ -n "$input_ep" && -n "$output_ep" ]] || fail "no 'listening input=… output=…' line in 10 s"
echo "daemon input=$input_ep output=$output_ep"

timeout 120 "$markerfill" record --from "$output_ep" --stream "$stream" --topic smoothed \
  --out "$work/recorded.csv" --timeout-ms 30000 --schedule-out "$work/schedule.json" \
  >"$work/record.log" 2>&1 &
record_pid=$!
# Let the subscription reach the daemon (ZeroMQ slow joiner). The first smoothed frame is
# published only after warm-up + lag frames, so this margin is generous.
sleep 1

timeout 120 "$markerfill" replay "$input" --to "$input_ep" --stream "$stream" --rate max \
  --status-from "$output_ep" >"$work/replay.log" 2>&1 || fail "markerfill replay failed"
wait "$record_pid"
record_rc=$?
record_pid=""
[[ $record_rc -eq 0 ]] || fail "markerfill record exited $record_rc"
cat "$work/replay.log" "$work/record.log"

echo "schedule: $(tr -d ' \n' <"$work/schedule.json" | head -c 300)"
grep -q '"late_swaps": *0' "$work/schedule.json" && schedule=() || schedule=(--model-schedule "$work/schedule.json")
"$markerfill" fill "$input" "$work/reference.csv" --lag "$lag" --warmup "$warmup" -q "${schedule[@]}" \
  >"$work/fill.log" 2>&1 || fail "markerfill fill failed: $(cat "$work/fill.log")"

units=$("$markerfill" info "$input" 2>/dev/null | awk '$1 == "units" {print $2}')
python3 - "$work/recorded.csv" "$work/reference.csv" "${units:-mm}" <<'PY' || fail "recordings differ"
import csv, math, sys

recorded_path, reference_path, unit = sys.argv[1:4]
# The recording is in mm (protocol v1); `fill` keeps the file's own unit.
scale = {"mm": 1.0, "cm": 10.0, "m": 1000.0}[unit]

def table(path):
    # "# units: U" comment lines (both files state their unit) are not part of the table.
    with open(path, newline="") as f:
        rows = [row for row in csv.reader(f) if not (row and row[0].startswith("#"))]
    return rows[0], rows[1:]

rec_header, rec = table(recorded_path)
ref_header, ref = table(reference_path)
if rec_header != ref_header:
    sys.exit(f"headers differ: {rec_header[:6]} vs {ref_header[:6]}")
if len(rec) != len(ref):
    sys.exit(f"{len(rec)} recorded frames, {len(ref)} expected (every frame exactly once)")
worst = 0.0
worst_sd = 0.0
filled = 0
for r, (a, b) in enumerate(zip(rec, ref)):
    for c, name in enumerate(rec_header):
        x, y = a[c], b[c]
        if name in ("frame", "time"):
            if x != y:
                sys.exit(f"row {r}: {name} {x} != {y}")
        elif name.endswith("_state"):
            # The wire has no 'coasted': the daemon sends it as filled.
            y = "filled" if y == "coasted" else y
            if x != y:
                sys.exit(f"row {r} {name}: recorded {x}, fill says {y}")
            filled += x == "filled"
        elif name.endswith("_predictor"):
            if x != y:
                sys.exit(f"row {r} {name}: recorded predictor {x!r}, fill says {y!r}")
        else:
            fx, fy = float(x), float(y) * scale
            if math.isnan(fx) or math.isnan(fy):
                if not (math.isnan(fx) and math.isnan(fy)):
                    sys.exit(f"row {r} {name}: recorded {x}, fill says {y} {unit}")
                continue
            error = abs(fx - fy)
            if name.endswith("_sd"):
                # sd travels as f32.
                worst_sd = max(worst_sd, error)
                if error > 1e-3 + 1e-6 * abs(fy):
                    sys.exit(f"row {r} {name}: sd {fx} mm vs {fy} mm")
            else:
                worst = max(worst, error)
                if error > 1e-3:
                    sys.exit(f"row {r} {name}: {fx} mm vs {fy} mm (|diff| {error:.3g} > 1e-3)")
if filled == 0:
    sys.exit("nothing was filled: the comparison would not test the smoother")
print(f"e2e: {len(rec)} frames match, {filled} filled samples, "
      f"max |diff| {worst:.3g} mm, sd {worst_sd:.3g} mm")
PY

# An output that cannot be created fails before record subscribes: exit 1, one line, at once.
start_s=$(date +%s)
"$markerfill" record --from "$output_ep" --stream "$stream" --out "$work/no_such_dir/take.c3d" \
  --timeout-ms 30000 >"$work/badpath.log" 2>&1
badpath_rc=$?
[[ $badpath_rc -eq 1 ]] || fail "record to a missing directory exited $badpath_rc: $(cat "$work/badpath.log")"
[[ $(wc -l <"$work/badpath.log") -eq 1 ]] || fail "not one line: $(cat "$work/badpath.log")"
(( $(date +%s) - start_s <= 3 )) || fail "record to a missing directory took more than 3 s"

# A write that fails mid-take (the file size limit fails it as a full disk does; SIGXFSZ is
# ignored so the write returns the error): exit 1, one line, the frames written before it kept
# in a C3D that reads as a trial of them.
cut_stream=e2e_cut
bash -c 'trap "" XFSZ; exec prlimit --fsize=65536 "$@"' _ "$markerfill" record \
  --from "$output_ep" --stream "$cut_stream" --out "$work/cut.c3d" --timeout-ms 30000 \
  >"$work/cut.log" 2>&1 &
record_pid=$!
sleep 1
timeout 120 "$markerfill" replay "$input" --to "$input_ep" --stream "$cut_stream" --rate max \
  --status-from "$output_ep" -q >"$work/replay_cut.log" 2>&1 || fail "replay to $cut_stream failed"
wait "$record_pid"
cut_rc=$?
record_pid=""
[[ $cut_rc -eq 1 ]] || fail "record past the size limit exited $cut_rc: $(cat "$work/cut.log")"
grep -q "frames written before it are in the file" "$work/cut.log" ||
  fail "record did not say the frames are kept: $(cat "$work/cut.log")"
kept=$(python3 - "$work/cut.c3d" <<'PY'
import struct, sys
data = open(sys.argv[1], "rb").read()
first, last = struct.unpack_from("<HH", data, 6)
print(last - first + 1)
PY
)
"$markerfill" info "$work/cut.c3d" >"$work/cut_info.log" 2>&1 ||
  fail "the kept recording does not read: $(cat "$work/cut_info.log")"
(( kept > 0 )) || fail "no frames kept in cut.c3d"
grep -q " $kept frames" "$work/cut.log" || fail "record's count differs from the file's $kept: $(cat "$work/cut.log")"
echo "e2e: record past a full disk kept $kept frames: $(cat "$work/cut.log")"
echo "1 passed, 0 failed"
