#!/usr/bin/env bash
# Measures how close `toch replay` sends to its schedule: plays a recording at speed 1, looped,
# for SECONDS onto loopback with `toch record` subscribed, and reads the send-time errors of its
# --timing-report (|actual − intended| on the steady clock, docs/RECORDING.md). Fails when their
# p99 exceeds P99_MS.
#   bench/replay_timing.sh [RECORDING.tochrec|CAPTURE.tochcap] [SECONDS] [P99_MS]
# Defaults: a sequence that `toch synth --config configs/synth_tiny.yaml` writes, 60 s, 1 ms.
# TOCH_BIN names the binary (default build/apps/toch); REPLAY_FLAGS adds flags to `toch replay`
# (`--realtime`); the report is left in $TMPDIR.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
toch=${TOCH_BIN:-$root/build/apps/toch}
seconds=${2:-60}
p99_limit_ms=${3:-1}
work=$(mktemp -d "${TMPDIR:-/tmp}/toch-replay-timing.XXXXXX")
if [[ ! -x $toch ]]; then
  echo "replay_timing: no toch binary at $toch; build it (cmake --build build --target toch)" \
    "or set TOCH_BIN" >&2
  exit 2
fi
recording=${1:-}
if [[ -z $recording ]]; then
  "$toch" synth --config "$root/configs/synth_tiny.yaml" --out "$work/data" >/dev/null
  recording=$(find "$work/data/test" -name '*.tochrec' | sort | head -n 1)
fi
port=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
endpoint="tcp://127.0.0.1:$port"
report="$work/timing.json"

"$toch" record --sub "$endpoint" --out "$work/received.tochcap" --topics frame \
  --duration-s "$((seconds + 5))" >"$work/record.log" &
recorder=$!
# The replayer waits 1 s for the recorder to join, then plays until Ctrl-C.
timeout --preserve-status -s INT "$((seconds + 1))" \
  "$toch" replay "$recording" --pub "$endpoint" --speed 1 --loop --wait-ms 1000 \
  --timing-report "$report" ${REPLAY_FLAGS:-} >"$work/replay.log"
kill -INT "$recorder" 2>/dev/null || true
wait "$recorder" || true

echo "replay_timing: $(cat "$work/replay.log")"
echo "replay_timing: $(cat "$work/record.log")"
/usr/bin/python3 - "$report" "$p99_limit_ms" <<'PY'
import json, sys
report, limit = json.load(open(sys.argv[1])), float(sys.argv[2])
e, first, last = report["send_error_ms"], report["first_tenth_ms"], report["last_tenth_ms"]
print("replay_timing: %d sends over %.1f s at speed %s%s; |actual - intended| ms: p50 %.4f, "
      "p90 %.4f, p99 %.4f, p99.9 %.4f, max %.4f, mean %.4f; p99 first tenth %.4f, last tenth %.4f"
      % (report["sent"], report["duration_s"], report["speed"],
         ", realtime" if report["realtime"] else "", e["p50_ms"], e["p90_ms"],
         e["p99_ms"], e["p999_ms"], e["max_ms"], e["mean_ms"], first["p99_ms"], last["p99_ms"]))
print("replay_timing: report %s" % sys.argv[1])
if e["p99_ms"] > limit:
    sys.exit("replay_timing: p99 %.4f ms is over the %.3g ms target" % (e["p99_ms"], limit))
PY
