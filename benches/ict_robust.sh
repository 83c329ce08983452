#!/usr/bin/env bash
# Fits the ICT prototype onto copies of identity targets that are moved, rotated by 10°
# (about an oblique axis: the head tilts and turns), and rescaled to millimetres and to
# metres, and compares the face correspondence error with the plain fit's. Needs
# ../shared. Prints a Markdown table (mm).
#   bash benches/ict_robust.sh [OUT_DIR] [TARGET_NUMBERS...]
# FIT_FLAGS adds flags to every fit (e.g. FIT_FLAGS='--backend cpu').
set -euo pipefail
cd "$(dirname "$0")/.."
S=../shared/data/ict-facekit
OUT=${1:-target/ict-robust}; shift || true
NUMS=${*:-0 1 2 3 4 5 6 7}
cargo build --release --quiet
B=target/release/facemorph
mkdir -p "$OUT"
$B rig --mesh $S/prototype_5k.obj --landmarks $S/landmarks68.csv --vertex-column prototype_vertex --out "$OUT/ict.rig.json" >/dev/null
# transform IN OUT SCALE ROT_DEG TX TY TZ: p' = SCALE * R(axis (1,1,0.3), ROT_DEG) p + t
transform() {
    python3 - "$@" <<'PY'
import math, sys
src, dst, scale, deg, tx, ty, tz = sys.argv[1], sys.argv[2], *map(float, sys.argv[3:])
ax = (1.0, 1.0, 0.3); n = math.sqrt(sum(a * a for a in ax)); x, y, z = (a / n for a in ax)
c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg)); C = 1 - c
R = [[c + x*x*C, x*y*C - z*s, x*z*C + y*s], [y*x*C + z*s, c + y*y*C, y*z*C - x*s], [z*x*C - y*s, z*y*C + x*s, c + z*z*C]]
with open(src) as f, open(dst, "w") as g:
    for line in f:
        if line.startswith("v "):
            p = list(map(float, line.split()[1:4]))
            q = [scale * sum(R[i][j] * p[j] for j in range(3)) + t for i, t in enumerate((tx, ty, tz))]
            g.write("v %.9g %.9g %.9g\n" % tuple(q))
        else:
            g.write(line)
PY
}
face() { $B score --json --prototype "$OUT/ict.rig.json" --morphed "$1/morphed.obj" --target "$2" --correspondence $S/prototype_5k_correspondence.csv --mm-per-unit "$3" | python3 -c "import json,sys; print('%.3f' % json.load(sys.stdin)['face_mean_mm'])"; }
echo "| target | plain | moved | rotated 10° | mm | m | worst change |"
echo "|---|---|---|---|---|---|---|"
for k in $NUMS; do
    t=$S/targets/identity_0$k.obj; d="$OUT/identity_0$k"; mkdir -p "$d"
    transform "$t" "$d/moved.obj" 1 0 35 -20 80
    transform "$t" "$d/rotated.obj" 1 10 0 0 0
    transform "$t" "$d/mm.obj" 10 0 0 0 0
    transform "$t" "$d/m.obj" 0.01 0 0 0 0
    $B fit --prototype "$OUT/ict.rig.json" --target "$t" --out "$d/plain" ${FIT_FLAGS:-} >/dev/null
    plain=$(face "$d/plain" "$t" 10)
    row="| identity_0$k | $plain"
    worst=0
    for v in moved:10 rotated:10 mm:1 m:1000; do
        name=${v%%:*}; unit=${v##*:}
        $B fit --prototype "$OUT/ict.rig.json" --target "$d/$name.obj" --out "$d/$name" ${FIT_FLAGS:-} >/dev/null
        e=$(face "$d/$name" "$d/$name.obj" "$unit")
        change=$(python3 -c "print('%.1f' % (100 * abs($e - $plain) / $plain))")
        worst=$(python3 -c "print(max($worst, $change))")
        row="$row | $e"
    done
    echo "$row | $worst% |"
done
