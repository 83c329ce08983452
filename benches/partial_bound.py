#!/usr/bin/env python3
"""What a partial scan's fit could be at best behind its edge: for the front halves and
face-only scans of held-out sets that `benches/heldout.py` has fitted, the error (ICT's
face part, mean, mm) on the part the scan covers and on the rest, beside an oracle for
the rest: the prototype as overlaid, moved by the one affine map that best fits it onto
the *ground truth* of the covered part (least squares), which no fit can know. Where
that oracle is no better than the fit behind the edge, no rule that carries the
prototype's shape into the missing part can do much better: what is missing there is
the head's own shape, which the scan does not show.

    python3 benches/partial_bound.py [--sets tune,tune2,...] [--label mir] [--cases front_half,face_only]

Reads DIR/SET/cases/CASE and DIR/SET/fits/LABEL/CASE (default DIR target/heldout);
fits nothing. A prototype vertex counts as covered where its ground truth lies within
2 mm of the scan, as `facemorph score` counts it. Needs ../shared and the peer's venv
(numpy, trimesh; made by heldout.py).
"""
import argparse
import json
import os

import heldout

TUNE_SETS = "tune,tune2,tune3,tune4,tune5,tune6,tune17,tune18,tune19,tune20"
COVERED_MM = 2.0


def vertices(np, path):
    return np.loadtxt([l for l in open(path) if l.startswith("v ")], usecols=(1, 2, 3))


def truth_positions(np, case_dir, corr):
    """Each prototype vertex's ground truth, and whether it lies in ICT's face part."""
    tv = vertices(np, os.path.join(case_dir, "truth.obj"))
    tf = np.array([[int(c.split("/")[0]) - 1 for c in l.split()[1:4]]
                   for l in open(os.path.join(case_dir, "truth.obj")) if l.startswith("f ")])
    tri = tf[corr[:, 1].astype(np.int64)]
    truth = sum(corr[:, 2 + k:3 + k] * tv[tri[:, k]] for k in range(3))
    return truth, (tri < heldout.FACE_PART).all(axis=1)


def affine_map(np, src, dst):
    """The affine map x -> [x, 1] A that best takes `src` onto `dst`."""
    a, *_ = np.linalg.lstsq(np.c_[src, np.ones(len(src))], dst, rcond=None)
    return lambda p: np.c_[p, np.ones(len(p))] @ a


def main():
    heldout.in_venv(__file__)
    import numpy as np
    import trimesh

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", default=TUNE_SETS)
    ap.add_argument("--label", default="mir")
    ap.add_argument("--cases", default="front_half,face_only")
    ap.add_argument("--out", default=os.path.join(heldout.ROOT, "target", "heldout"))
    a = ap.parse_args()
    corr = np.loadtxt(os.path.join(heldout.SHARED, "prototype_5k_correspondence.csv"), delimiter=",", skiprows=1)
    print("| set | case | covered | face | covered part | the rest | overlay, the rest "
          "| oracle affine, the rest | face, the rest from the oracle |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = {}
    for case in a.cases.split(","):
        for s in a.sets.split(","):
            case_dir = os.path.join(a.out, s, "cases", case)
            fit_dir = os.path.join(a.out, s, "fits", a.label, case)
            if not os.path.exists(os.path.join(fit_dir, "morphed.obj")):
                print("| %s | %s | not fitted under %s |" % (s, case, a.label))
                continue
            mm = json.load(open(os.path.join(case_dir, "case.json")))["mm_per_unit"]
            truth, face = truth_positions(np, case_dir, corr)
            scan = trimesh.load(os.path.join(case_dir, "target.obj"), process=False)
            _, to_scan, _ = trimesh.proximity.closest_point(scan, truth)
            covered = to_scan * mm < COVERED_MM
            rest = face & ~covered
            fit = vertices(np, os.path.join(fit_dir, "morphed.obj"))
            overlay = vertices(np, os.path.join(fit_dir, "placed_prototype.obj"))
            oracle = affine_map(np, overlay[covered], truth[covered])(overlay)

            def err(p):
                return np.linalg.norm(p - truth, axis=1) * mm

            e_fit, e_oracle = err(fit), err(oracle)
            r = [covered[face].mean() * 100, e_fit[face].mean(), e_fit[face & covered].mean(), e_fit[rest].mean(),
                 err(overlay)[rest].mean(), e_oracle[rest].mean(), np.where(covered, e_fit, e_oracle)[face].mean()]
            rows.setdefault(case, []).append(r)
            print("| %s | %s | %.0f%% | %s |" % (s, case, r[0], " | ".join("%.2f" % x for x in r[1:])))
    for case, rs in rows.items():
        rs = np.array(rs)
        for name, f in (("median", np.median), ("mean", np.mean)):
            print("| %s of %d | %s | %.0f%% | %s |" % (name, len(rs), case, f(rs[:, 0]),
                                                        " | ".join("%.2f" % x for x in f(rs[:, 1:], axis=0))))


if __name__ == "__main__":
    main()
