#!/usr/bin/env bash
# Fits the ICT FaceKit prototype (rigged from its 68 landmarks) onto the 8 identity
# targets with default settings and scores the fit and the baselines against ground
# truth. Prints a Markdown table (millimetres, seconds). Needs ../shared.
#   bash benches/ict_eval.sh [OUT_DIR] [extra fit flags...]
# Then a second table: the GA fit's error by rig region (where on the head the error is).
set -euo pipefail
cd "$(dirname "$0")/.."
S=../shared/data/ict-facekit
OUT=${1:-target/ict-eval}; shift || true
cargo build --release --quiet
B=target/release/facemorph
mkdir -p "$OUT"
$B rig --mesh $S/prototype_5k.obj --landmarks $S/landmarks68.csv --vertex-column prototype_vertex --out "$OUT/ict.rig.json" >/dev/null
score() { $B score --json --prototype "$OUT/ict.rig.json" --morphed "$1" --target "$2" --correspondence $S/prototype_5k_correspondence.csv; }
echo "| target | method | face mean | face p95 | all mean | landmarks | surface | time (s) |"
echo "|---|---|---|---|---|---|---|---|"
for t in $S/targets/identity_0*.obj; do
    name=$(basename "$t" .obj)
    d="$OUT/$name"
    start=$(date +%s.%N)
    $B fit --prototype "$OUT/ict.rig.json" --target "$t" --out "$d" "$@" >/dev/null
    secs=$(echo "$(date +%s.%N) - $start" | bc)
    for m in placed_prototype:unchanged similarity_prototype:similarity initial_morph:detected-only-RBF morphed:GA-fit; do
        file=${m%%:*}; label=${m##*:}
        score "$d/$file.obj" "$t" | python3 -c "
import json,sys; s=json.load(sys.stdin)
print('| $name | $label | %.2f | %.2f | %.2f | %.2f | %.2f | %s |' % (s['face_mean_mm'], s['face_p95_mm'], s['all_mean_mm'], s['landmark_mean_mm'], s['surface_mean_mm'], '%.1f' % $secs if '$label' == 'GA-fit' else ''))"
    done
done
echo
echo "GA fit, mean correspondence error by region (mm):"
echo
echo "| target | face | jaw | scalp | back of head | neck | left ear | right ear |"
echo "|---|---|---|---|---|---|---|---|"
for t in $S/targets/identity_0*.obj; do
    name=$(basename "$t" .obj)
    score "$OUT/$name/morphed.obj" "$t" | python3 -c "
import json,sys; r=json.load(sys.stdin)['region_mean_mm']
print('| $name | ' + ' | '.join('%.2f' % r[k] for k in ('face','jaw','scalp','back_of_head','neck','left_ear','right_ear')) + ' |')"
done
