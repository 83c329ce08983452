#!/usr/bin/env python3
"""Cost as work grows (issue "Fast where it counts", item 6): how a fit's target
preparation and dense stage grow with the target's size, and how each evaluator's
throughput grows with the population.

    python3 benches/scaling.py [--out DIR] [--sizes 5000,...] [--populations 1024,...]

Sizes: one ICT head (the test set's identity_a surface, drawn as benches/heldout.py
draws it) decimated (quadric, fast_simplification) or subdivided (trimesh) to about
7k-200k triangles (a quadric decimation to 5k or 6k made a non-manifold edge on this head), each fitted with `--generations 1 --polish 0 --population 4` (the
dense stage does not depend on the GA; see docs/dense-stage.md) and timed from
`report.json`; the growth exponent between sizes is printed (1 = linear, 2 = quadratic).
Populations: `facemorph bench` on the same head at P = 1k-64k, CPU and lavapipe's
separate variant in one run. Needs ../shared and the venv benches/heldout.py makes
(target/peer-venv); never run in CI.
"""
import argparse
import json
import math
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(ROOT, "..", "shared", "data", "ict-facekit")
VENV_PY = os.path.join(ROOT, "target", "peer-venv", "bin", "python")


def write_obj(path, v, f):
    with open(path, "w") as out:
        for p in v:
            out.write("v %.7f %.7f %.7f\n" % tuple(p))
        for t in f:
            out.write("f %d %d %d\n" % (t[0] + 1, t[1] + 1, t[2] + 1))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "scaling"))
    ap.add_argument("--sizes", default="7000,11000,22288,50000,100000,200000")
    ap.add_argument("--populations", default="1024,4096,16384,65536")
    ap.add_argument("--repeats", default="1")
    a = ap.parse_args()
    if os.environ.get("SCALING_INNER") != "1":
        if not os.path.exists(VENV_PY):
            sys.exit("run benches/heldout.py once first: it makes target/peer-venv")
        os.execve(VENV_PY, [VENV_PY, os.path.abspath(__file__)] + sys.argv[1:], dict(os.environ, SCALING_INNER="1"))
    import numpy as np
    import trimesh
    import fast_simplification

    subprocess.check_call(["cargo", "build", "--release", "--quiet"], cwd=ROOT)
    fm = os.path.join(ROOT, "target", "release", "facemorph")
    os.makedirs(a.out, exist_ok=True)
    rig = os.path.join(a.out, "ict.rig.json")
    subprocess.check_call([fm, "rig", "--mesh", os.path.join(SHARED, "prototype_5k.obj"), "--landmarks",
                           os.path.join(SHARED, "landmarks68.csv"), "--vertex-column", "prototype_vertex",
                           "--out", rig], stdout=subprocess.DEVNULL)
    src = os.path.join(ROOT, "target", "heldout", "test", "cases", "identity_a", "truth.obj")
    if not os.path.exists(src):
        sys.exit("run `python3 benches/heldout.py --set test` once first: it draws the head")
    head = trimesh.load(src, process=False)
    v0, f0 = np.asarray(head.vertices), np.asarray(head.faces)

    print("| triangles | prepare target s | dense s | dense iterations | fit s |")
    print("|---|---|---|---|---|")
    rows = []
    for want in [int(x) for x in a.sizes.split(",")]:
        v, f = v0, f0
        if want < len(f0):
            v, f = fast_simplification.simplify(v0, f0.astype(np.int32), target_reduction=1 - want / len(f0))
        elif want > len(f0):
            # Triangles go as 1/edge²; subdivide_to_size splits every edge over the limit.
            edges = np.linalg.norm(v0[f0[:, [1, 2, 0]]] - v0[f0], axis=2)
            v, f = trimesh.remesh.subdivide_to_size(v0, f0, max_edge=1.8 * edges.mean() * math.sqrt(len(f0) / want))
        d = os.path.join(a.out, "size_%d" % len(f))
        os.makedirs(d, exist_ok=True)
        target = os.path.join(d, "target.obj")
        write_obj(target, v, f)
        p = subprocess.run([fm, "fit", "--prototype", rig, "--target", target, "--out", os.path.join(d, "fit"),
                            "--generations", "1", "--polish", "0", "--population", "4"], capture_output=True, text=True)
        if p.returncode != 0:
            print("| %d | refused: %s | | | |" % (len(f), p.stderr.strip().splitlines()[-1]))
            continue
        r = json.load(open(os.path.join(d, "fit", "report.json")))
        t = r["timings_s"]
        its = sum(s["iterations"] for s in r["dense_steps"])
        rows.append((len(f), t["prepare_target"], t["dense"]))
        print("| %d | %.2f | %.2f | %d | %.2f |" % (len(f), t["prepare_target"], t["dense"], its, t["total"]))
        sys.stdout.flush()
    if len(rows) > 1:
        n = np.log([r[0] for r in rows])
        for k, name in [(1, "prepare target"), (2, "dense stage")]:
            slope = np.polyfit(n, np.log([r[k] for r in rows]), 1)[0]
            print("%s: time ~ n^%.2f over %d to %d triangles" % (name, slope, rows[0][0], rows[-1][0]))

    print()
    bench = os.path.join(a.out, "bench.json")
    subprocess.check_call([fm, "bench", "--prototype", rig, "--target", src, "--populations", a.populations,
                           "--repeats", a.repeats, "--variants", "separate", "--ga-population", "0", "--json", bench],
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    b = json.load(open(bench))
    print("| P | %s |" % " | ".join(sorted({r["backend"] for r in b["rows"]})))
    print("|---|%s" % ("---|" * len({r["backend"] for r in b["rows"]})))
    for p in sorted({r["population"] for r in b["rows"]}):
        cells = [r for r in b["rows"] if r["population"] == p]
        cells.sort(key=lambda r: r["backend"])
        print("| %d | %s |" % (p, " | ".join("%.0f" % r["candidates_per_s"] for r in cells)))
    print("(candidates/s; %s; %s)" % (b["cpu"], b["device"]))


if __name__ == "__main__":
    main()
