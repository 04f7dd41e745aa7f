#!/usr/bin/env bash
# The daemon, a recorder of the smoothed topic and `replay --rate max` started at the same
# moment, default settings, several rounds: the recorder, which keeps up, must get every frame
# (it used to miss the frames published before its subscription reached a daemon that had just
# started listening).
# Usage: e2e_start_together.sh MARKERFILL MARKERFILLD INPUT FRAMES WORKDIR [ROUNDS]
# Exit 77 (ctest SKIP_RETURN_CODE) when markerfilld has not been built.
set -u
markerfill=$1 markerfilld=$2 input=$3 frames=$4 work=$5 rounds=${6:-6}
if [[ -z "$markerfilld" || ! -x "$markerfilld" ]]; then
  echo "SKIP: markerfilld not built ('$markerfilld')"
  exit 77
fi
rm -rf "$work" && mkdir -p "$work" || exit 1
failed=0
for ((round = 1; round <= rounds; round++)); do
  read -r in_port out_port < <(python3 -c '
import socket
s = [socket.socket() for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*(x.getsockname()[1] for x in s))')
  "$markerfilld" --input "tcp://127.0.0.1:$in_port" --output "tcp://127.0.0.1:$out_port" \
    >"$work/daemon$round.log" 2>&1 &
  daemon=$!
  "$markerfill" record --from "tcp://127.0.0.1:$out_port" --stream together --topic smoothed \
    --out "$work/out$round.csv" --timeout-ms 20000 >"$work/record$round.log" 2>&1 &
  recorder=$!
  "$markerfill" replay "$input" --to "tcp://127.0.0.1:$in_port" --status-from "tcp://127.0.0.1:$out_port" \
    --stream together --rate max \
    >"$work/replay$round.log" 2>&1
  replay_rc=$?
  wait $recorder
  record_rc=$?
  kill $daemon 2>/dev/null
  wait $daemon 2>/dev/null
  rows=$(grep -vc '^#' "$work/out$round.csv" 2>/dev/null)
  got=$((${rows:-1} - 1))
  echo "round $round: replay exit $replay_rc, record exit $record_rc, $got of $frames frames"
  if [[ $replay_rc != 0 || $record_rc != 0 || $got != "$frames" ]]; then
    failed=1
    tail -3 "$work/record$round.log" "$work/replay$round.log"
  fi
done
[[ $failed == 0 ]] && echo "1 passed, 0 failed" || { echo "FAIL"; exit 1; }
