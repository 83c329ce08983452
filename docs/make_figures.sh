#!/usr/bin/env bash
# Makes the README's figures with facemorph's own renderer (a GPU adapter is needed;
# lavapipe works): the demo, one ICT FaceKit target and the Demosthenes scan, each
# fitted with --render, and copies them into docs/figures/. Needs ../shared for the
# last two.
#   bash docs/make_figures.sh [WORK_DIR]     (NO_SWEEP=1: the fits' figures only)
set -euo pipefail
cd "$(dirname "$0")/.."
S=../shared/data
W=${1:-target/figures}
cargo build --release --quiet
B=target/release/facemorph
mkdir -p "$W" docs/figures
$B demo --out "$W/demo" --render >/dev/null
$B rig --mesh $S/ict-facekit/prototype_5k.obj --landmarks $S/ict-facekit/landmarks68.csv \
    --vertex-column prototype_vertex --out "$W/ict.rig.json" >/dev/null
$B fit --prototype "$W/ict.rig.json" --target $S/ict-facekit/targets/identity_00.obj \
    --out "$W/identity_00" --render >/dev/null
$B fit --prototype "$W/ict.rig.json" --target $S/real-heads/demosthenes.obj \
    --out "$W/demosthenes" --render ${DEMOSTHENES_FLAGS:-} >/dev/null
[ -n "${NO_SWEEP:-}" ] || $B sweep --prototype "$W/ict.rig.json" --target $S/ict-facekit/targets/identity_00.obj \
    --correspondence $S/ict-facekit/prototype_5k_correspondence.csv \
    --populations 16,64,256 --seeds 1,2,3 --projection replace,evaluate --evaluations 6400 \
    --out "$W/sweep" >/dev/null 2>&1
if [ -z "${NO_SWEEP:-}" ]; then
    cp "$W/sweep/convergence.png" docs/figures/sweep_identity_00_convergence.png
    cp "$W/sweep/final_e.png" docs/figures/sweep_identity_00_final_e.png
fi
for d in demo identity_00 demosthenes; do
    for f in points views expressions error convergence; do
        cp "$W/$d/$f.png" "docs/figures/${d}_$f.png"
    done
done
echo "figures in docs/figures"
