#!/usr/bin/env bash
# Fits the 8 ICT identity targets four ways in one run, as 8 separate `facemorph fit`
# runs, as one `facemorph batch --jobs 1 --prefetch off`, one `--jobs 1 --prefetch on`
# and one with batch's defaults (as many targets at once as the machine has cores) over
# the same folder, REPEATS times alternating, and prints seconds per target for each
# round; then a scored batch's summary table.
# Needs ../shared.   bash benches/ict_batch.sh [OUT_DIR] [extra fit flags...]
set -euo pipefail
cd "$(dirname "$0")/.."
S=../shared/data/ict-facekit
OUT=${1:-target/ict-batch}; shift || true
cargo build --release --quiet
B=target/release/facemorph
rm -rf "$OUT"; mkdir -p "$OUT"
$B rig --mesh $S/prototype_5k.obj --landmarks $S/landmarks68.csv --vertex-column prototype_vertex --out "$OUT/ict.rig.json" >/dev/null
# REPEATS (default 2) rounds of separate fits and the three batches, alternating, so the
# machine's drift hits every way alike.
for r in $(seq 1 "${REPEATS:-2}"); do
    rm -rf "$OUT/separate" "$OUT/batch"
    start=$(date +%s.%N)
    for t in $S/targets/identity_0*.obj; do
        $B fit --prototype "$OUT/ict.rig.json" --target "$t" --out "$OUT/separate/$(basename "$t" .obj)" "$@" >/dev/null 2>&1
    done
    sep=$(echo "$(date +%s.%N) - $start" | bc)
    start=$(date +%s.%N)
    $B batch --prototype "$OUT/ict.rig.json" --targets $S/targets --out "$OUT/batch" --jobs 1 --prefetch off "$@" >/dev/null 2>&1
    bat=$(echo "$(date +%s.%N) - $start" | bc)
    rm -rf "$OUT/batch"
    start=$(date +%s.%N)
    $B batch --prototype "$OUT/ict.rig.json" --targets $S/targets --out "$OUT/batch" --jobs 1 --prefetch on "$@" >/dev/null 2>&1
    pre=$(echo "$(date +%s.%N) - $start" | bc)
    rm -rf "$OUT/batch"
    start=$(date +%s.%N)
    $B batch --prototype "$OUT/ict.rig.json" --targets $S/targets --out "$OUT/batch" "$@" >/dev/null 2>&1
    par=$(echo "$(date +%s.%N) - $start" | bc)
    python3 -c "
d = lambda x: '%.1f%% %s' % (abs(100 * (1 - x / $sep)), 'less' if x <= $sep else 'more')
print('round $r: separate fits %.2f s per target; batch, one at a time, %.2f s (%s); with the next target prepared on a second thread %.2f s (%s); the defaults ($(nproc) at a time) %.2f s (%s)' % ($sep/8, $bat/8, d($bat), $pre/8, d($pre), $par/8, d($par)))"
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
for r in sorted((json.loads(l) for l in open(sys.argv[1])), key=lambda r: r["name"]):
    s = r.get("score") or {}
    mm = lambda k: "%.2f" % (10 * s[k]) if k in s and s[k] is not None else "-"
    print("| %s | %s | %.2f | %s | %s | %s | %s | %.1f |" % (r["name"], r["status"], r.get("final_e", float("nan")),
          mm("face_mean"), mm("face_p95"), mm("all_mean"), mm("landmark_mean"), r.get("seconds", 0)))
PY
