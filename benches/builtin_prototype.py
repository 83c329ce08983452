#!/usr/bin/env python3
"""The built-in prototype head (what `facemorph fit` uses with no --prototype) against the
ICT prototype on the held-out sets' heads (benches/heldout.py), by the one
correspondence both carry: the 68 iBUG landmarks. The built-in head knows its own by
construction, ICT's ground truth has them at landmarks68.csv's head vertices, so each
fit is scored by the mean distance (mm) of its rig's 68 landmark vertices from the
truth's, per group (jaw, brows, nose, eyes, lips) and overall.

Over the heads that both fit, the error is also split into the offset each landmark
has on every head alike (its mean error vector over the heads: where that prototype's
landmark sits against ICT's definition of it, or a bias of the fit) and what is left,
which varies from head to head.

    python3 benches/builtin_prototype.py [--set test|tune...] [--out DIR] [--label NAME] [--only KINDS]

The ICT prototype's fits are heldout.py's, under its --label (default `default`, the
defaults with no flags), reused where the build and flags match; the built-in head's go
under fits/builtin. Needs ../shared and the peer's venv (heldout.py makes it); never run
in CI.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import heldout as H  # noqa: E402

GROUPS = [("jaw", 0, 17), ("brows", 17, 27), ("nose", 27, 36), ("eyes", 36, 48), ("lips", 48, 68)]


def landmark_errors(np, fit_dir, truth_landmarks, mm):
    """Per-landmark error vectors (68 × 3, mm) of a fit's rig landmarks against the truth's."""
    rig = json.load(open(os.path.join(fit_dir, "rig.json")))
    verts = np.loadtxt([l for l in open(os.path.join(fit_dir, "morphed.obj")) if l.startswith("v ")],
                       usecols=(1, 2, 3))
    return (verts[np.asarray(rig["landmarks68"])] - truth_landmarks) * mm


def turn_to_ict(np, truth, neutral):
    """The rotation taking a case's truth (moved, tilted, rescaled) into ICT's frame, so
    that error vectors of different cases add up: the best over all its vertices."""
    a, b = truth - truth.mean(axis=0), neutral - neutral.mean(axis=0)
    u, _, vt = np.linalg.svd(b.T @ a)
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    return u @ d @ vt


def row(np, name, e):
    d = np.linalg.norm(e, axis=-1)
    return "| %s | %.2f | %s |" % (name, d.mean(), " | ".join("%.2f" % d[..., a:b].mean() for _, a, b in GROUPS))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", choices=sorted(H.SEEDS), default="test")
    ap.add_argument("--out", default=os.path.join(H.ROOT, "target", "heldout"))
    ap.add_argument("--label", default="default", help="heldout.py's label for the ICT prototype's fits")
    ap.add_argument("--only", default="", help="comma-separated kinds (default all)")
    a = ap.parse_args()
    H.in_venv(__file__)
    import numpy as np
    import trimesh

    fm, build = H.release_build()
    base, cases_dir, rig = H.prepare_set(np, trimesh, fm, a.out, a.set, H.SEEDS[a.set])
    head_vertex = np.loadtxt(os.path.join(H.SHARED, "landmarks68.csv"), delimiter=",", skiprows=1,
                             usecols=(2,)).astype(int)
    neutral = np.loadtxt([l for l in open(os.path.join(H.SHARED, "head_neutral.obj")) if l.startswith("v ")],
                         usecols=(1, 2, 3))
    kinds = a.only.split(",") if a.only else H.KINDS
    names = " | ".join(g for g, _, _ in GROUPS)
    print("| case | prototype | 68 landmarks, mm | %s |" % names)
    print("|---|---|---|%s" % ("---|" * len(GROUPS)))
    both = {"built-in": [], "ICT": []}
    for kind in kinds:
        cd = os.path.join(cases_dir, kind)
        mm = json.load(open(os.path.join(cd, "case.json")))["mm_per_unit"]
        truth_all = np.loadtxt([l for l in open(os.path.join(cd, "truth.obj")) if l.startswith("v ")],
                               usecols=(1, 2, 3))
        truth, turn = truth_all[head_vertex], turn_to_ict(np, truth_all, neutral)
        errors = {}
        for name, proto, fit_dir in [("built-in", None, os.path.join(base, "fits", "builtin", kind)),
                                     ("ICT", rig, os.path.join(base, "fits", a.label, kind))]:
            if H.run_ours(fm, proto, cd, fit_dir, "", build) is None:
                print("| %s | %s | failed: %s |%s" % (kind, name, open(os.path.join(fit_dir, "error.txt")).read()
                                                      .strip().splitlines()[-1][:120], " |" * len(GROUPS)))
                continue
            errors[name] = landmark_errors(np, fit_dir, truth, mm) @ turn.T
            print(row(np, "%s | %s" % (kind, name), errors[name]))
        if len(errors) == 2:
            for name, e in errors.items():
                both[name].append(e)
        sys.stdout.flush()
    n = len(both["ICT"])
    print("\nOver the %d heads both fit (mm): the error, the offset each landmark has on every head alike "
          "(the norm of its mean error vector), and what is left once that is taken out:\n" % n)
    print("| prototype | part | 68 landmarks | %s |" % names)
    print("|---|---|---|%s" % ("---|" * len(GROUPS)))
    for name, es in both.items():
        if not es:
            continue
        e = np.asarray(es)
        bias = e.mean(axis=0)
        print(row(np, "%s | error" % name, e))
        print(row(np, "%s | the same on every head" % name, bias))
        print(row(np, "%s | what is left" % name, e - bias))


if __name__ == "__main__":
    main()
