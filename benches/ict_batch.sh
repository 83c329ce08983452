#!/usr/bin/env bash
# Fits the 8 ICT identity targets three ways in one run, as 8 separate `facemorph fit`
# runs, as one `facemorph batch --prefetch off` and as one `--prefetch on` over the same
# folder, REPEATS times alternating, and prints seconds per target for each round; then
# a scored batch's summary table.
# Needs ../shared.   bash benches/ict_batch.sh [OUT_DIR] [extra fit flags...]
set -euo pipefail
cd "$(dirname "$0")/.."
S=../shared/data/ict-facekit
OUT=${1:-target/ict-batch}; shift || true
cargo build --release --quiet
B=target/release/facemorph
rm -rf "$OUT"; mkdir -p "$OUT"
$B rig --mesh $S/prototype_5k.obj --landmarks $S/landmarks68.csv --vertex-column prototype_vertex --out "$OUT/ict.rig.json" >/dev/null
# REPEATS (default 2) rounds of separate fits, a batch, and a batch with --prefetch on,
# alternating, so the machine's drift hits every way alike.
for r in $(seq 1 "${REPEATS:-2}"); do
    rm -rf "$OUT/separate" "$OUT/batch"
    start=$(date +%s.%N)
    for t in $S/targets/identity_0*.obj; do
        $B fit --prototype "$OUT/ict.rig.json" --target "$t" --out "$OUT/separate/$(basename "$t" .obj)" "$@" >/dev/null 2>&1
    done
    sep=$(echo "$(date +%s.%N) - $start" | bc)
    start=$(date +%s.%N)
    $B batch --prototype "$OUT/ict.rig.json" --targets $S/targets --out "$OUT/batch" --prefetch off "$@" >/dev/null 2>&1
    bat=$(echo "$(date +%s.%N) - $start" | bc)
    rm -rf "$OUT/batch"
    start=$(date +%s.%N)
    $B batch --prototype "$OUT/ict.rig.json" --targets $S/targets --out "$OUT/batch" --prefetch on "$@" >/dev/null 2>&1
    pre=$(echo "$(date +%s.%N) - $start" | bc)
    python3 -c "
d = lambda x: '%.1f%% %s' % (abs(100 * (1 - x / $sep)), 'less' if x <= $sep else 'more')
print('round $r: separate fits %.2f s per target; batch %.2f s per target (%s); batch preparing the next target on a second thread %.2f s (%s)' % ($sep/8, $bat/8, d($bat), $pre/8, d($pre)))"
done
# Then the summary table: a batch over a manifest that gives each target its ground
# truth, so the summary has the scores (scoring is not part of the timing above).
{
    echo "target,correspondence"
    for t in $S/targets/identity_0*.obj; do echo "$(realpath "$t"),$(realpath $S/prototype_5k_correspondence.csv)"; done
} > "$OUT/manifest.csv"
$B batch --prototype "$OUT/ict.rig.json" --targets "$OUT/manifest.csv" --out "$OUT/scored" "$@" >/dev/null 2>&1
echo
echo "| target | status | final E | face mean (mm) | face p95 (mm) | all mean (mm) | landmarks (mm) | s |"
echo "|---|---|---|---|---|---|---|---|"
python3 - "$OUT/scored/summary.jsonl" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    r = json.loads(line)
    s = r.get("score") or {}
    mm = lambda k: "%.2f" % (10 * s[k]) if k in s and s[k] is not None else "-"
    print("| %s | %s | %.2f | %s | %s | %s | %s | %.1f |" % (r["name"], r["status"], r.get("final_e", float("nan")),
          mm("face_mean"), mm("face_p95"), mm("all_mean"), mm("landmark_mean"), r.get("seconds", 0)))
PY
