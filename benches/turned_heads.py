#!/usr/bin/env python3
"""Heads turned any way: each case of a held-out set (benches/heldout.py) turned by a
uniform random rotation and moved (seed 31 unless --seed), fitted with `facemorph fit`
defaults and no flags, and scored like the set (ICT's face part and the whole head, mm)
beside the same case fitted upright (the set's run under --upright-label).

    python3 benches/turned_heads.py [--set test] [--seed N] [--upright-label LABEL] [--only KINDS]

The set's cases must exist (run heldout.py on the set first). Needs ../shared and the
peer's venv (heldout.py makes it); never run in CI.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import heldout as H  # noqa: E402


def uniform_rotation(np, rng):
    """A rotation drawn uniformly (a random unit quaternion)."""
    w, x, y, z = (lambda q: q / np.linalg.norm(q))(rng.normal(size=4))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_obj(np, path):
    lines = open(path).read().splitlines()
    v = np.array([[float(t) for t in l.split()[1:4]] for l in lines if l.startswith("v ")])
    f = np.array([[int(t.split("/")[0]) - 1 for t in l.split()[1:4]] for l in lines if l.startswith("f ")])
    return v, f


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", default="test")
    ap.add_argument("--seed", type=int, default=31)
    ap.add_argument("--upright-label", default="s27", help="the set's heldout.py run to compare with")
    ap.add_argument("--only", default="", help="comma-separated kinds")
    ap.add_argument("--out", default=os.path.join(H.ROOT, "target", "heldout"))
    a = ap.parse_args()
    H.in_venv(__file__)
    import numpy as np

    fm, build = H.release_build()
    base = os.path.join(os.path.abspath(a.out), a.set)
    rig = os.path.join(base, "ict.rig.json")
    upright = {}
    path = os.path.join(base, a.upright_label + ".json")
    if os.path.exists(path):
        upright = {r["case"]: r["ours"] for r in json.load(open(path))["rows"] if "ours" in r}
    rng = np.random.default_rng(a.seed)
    only = set(filter(None, a.only.split(",")))
    print("| case | turned by | own axes off the file's | face | whole | upright face | upright whole | s |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for kind in H.KINDS:
        src = os.path.join(base, "cases", kind)
        # Drawn for every kind, so a case's turn does not depend on --only.
        rot = uniform_rotation(np, rng)
        shift = rng.uniform(-20, 20, 3)
        if (only and kind not in only) or not os.path.isdir(src):
            continue
        mm = json.load(open(os.path.join(src, "case.json")))["mm_per_unit"]
        d = os.path.join(base, "turned_%d" % a.seed, kind)
        os.makedirs(d, exist_ok=True)
        for name in ["target", "truth"]:
            v, f = read_obj(np, os.path.join(src, name + ".obj"))
            H.write_obj(os.path.join(d, name + ".obj"), v @ rot.T + shift / mm, f,
                        "held-out case %s turned (seed %d)" % (kind, a.seed))
        fit_dir = os.path.join(d, "fit")
        secs = H.run_ours(fm, rig, d, fit_dir, "", build)
        angle = np.degrees(np.arccos(np.clip((np.trace(rot) - 1) / 2, -1, 1)))
        if secs is None:
            why = open(os.path.join(fit_dir, "error.txt")).read().strip().splitlines()[-1]
            print("| %s | %.0f° | | refused: %s | | | | |" % (kind, angle, why[:200]))
            rows.append({"case": kind, "refused": why})
            continue
        s = H.score(fm, rig, os.path.join(fit_dir, "morphed.obj"), d, mm)
        axes = json.load(open(os.path.join(fit_dir, "report.json"))).get("target_axes") or {}
        off = (axes.get("turn") or {}).get("off_axes_deg")
        u = upright.get(kind, {})
        cell = lambda x: "%.2f" % x if x is not None else "-"
        print("| %s | %.0f° | %s | %.2f | %.2f | %s | %s | %.1f |" % (
            kind, angle, "%.0f°" % off if off else "not turned", s["face"], s["whole"], cell(u.get("face")),
            cell(u.get("whole")), secs))
        sys.stdout.flush()
        rows.append({"case": kind, "turned_deg": angle, "off_axes_deg": off, "ours": s, "upright": u,
                     "seconds": secs})
    done = [r for r in rows if "ours" in r and r["upright"]]
    if done:
        gaps = [abs(r["ours"]["face"] - r["upright"]["face"]) for r in done]
        print("\n%d of %d fitted; face within %.3f mm of upright at worst (median %.3f)" % (
            len(done), len(rows), max(gaps), float(np.median(gaps))))
    json.dump({"set": a.set, "seed": a.seed, "rows": rows},
              open(os.path.join(base, "turned_%d.json" % a.seed), "w"), indent=1)


if __name__ == "__main__":
    main()
