#!/usr/bin/env python3
"""Heads with their eyes shut or half shut, for the eyes' template rule (`facemorph fit
--eyes-shut`): ICT heads drawn from the identity and expression modes with ICT's
eyeBlink (both eyes shut, nearly, half; one eye shut; shut with a smile; shut with the
eyes' and mouth's holes filled as a scan has them; a squint) beside heads with their
eyes open (sigma 1 and 1.8), so that a rule that closes the template's eyes is seen to
leave open eyes alone. A *tune* set (four draws, seeds 4001-4004: the rule's lines are
chosen on it) and a *test* set (two draws, seeds 4101-4102, reported) of the same kinds.

Each head is fitted with `facemorph fit` (prototype_5k rigged from landmarks68.csv) and
scored like the held-out sets (ICT's face part and the whole head, mm), with the
eyelids' error (the rig's four eyelid regions, mm) and what the fit's report says of the
eyes.

    python3 benches/eyes_shut.py [--set tune|test] [--label NAME] [--flags "FIT FLAGS"] [--out DIR]

Cases and fits are kept under DIR (default target/eyes_shut) and reused as heldout.py
keeps them. Needs ../shared and the peer's venv (heldout.py makes it); never run in CI.
"""
import argparse
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import heldout as H  # noqa: E402
import unusual_heads as U  # noqa: E402

SEEDS = {"tune": [4001, 4002, 4003, 4004], "test": [4101, 4102]}
SMILE = {"mouthSmile_L": 0.7, "mouthSmile_R": 0.7, "cheekSquint_L": 0.3, "cheekSquint_R": 0.3}
# kind -> (sigma, expression weights, holes filled)
KINDS = {
    "shut": (1.0, {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}, False),
    "nearly_shut": (1.0, {"eyeBlink_L": 0.7, "eyeBlink_R": 0.7}, False),
    "half_shut": (1.0, {"eyeBlink_L": 0.4, "eyeBlink_R": 0.4}, False),
    "wink": (1.0, {"eyeBlink_L": 1.0}, False),
    "shut_smile": (1.0, dict(SMILE, eyeBlink_L=1.0, eyeBlink_R=1.0), False),
    "shut_filled": (1.0, {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}, True),
    "squint": (1.0, {"eyeSquint_L": 0.8, "eyeSquint_R": 0.8, "cheekSquint_L": 0.5, "cheekSquint_R": 0.5}, False),
    "open": (1.0, {}, False),
    "open_wide": (1.8, {}, False),
}
LIDS = ["upper_eyelid_left", "upper_eyelid_right", "lower_eyelid_left", "lower_eyelid_right"]


def make_cases(np, trimesh, out, seed):
    rng = np.random.default_rng(seed)
    neutral = trimesh.load(os.path.join(H.SHARED, "head_neutral.obj"), process=False)
    base, faces = np.asarray(neutral.vertices, float), np.asarray(neutral.faces)
    ident, expr, names = H.load_modes(np)
    ex = {n: i for i, n in enumerate(names)}
    for kind, (sigma, e, filled) in KINDS.items():
        v = base + np.tensordot(rng.normal(0.0, sigma, len(ident)), ident, axes=1)
        for n, x in e.items():
            v = v + x * expr[ex[n]]
        tv, tf = (U.fill_holes(np, v, faces, 0.25) if filled else (v, faces))
        d = os.path.join(out, kind)
        os.makedirs(d, exist_ok=True)
        H.write_obj(os.path.join(d, "target.obj"), tv, tf, "facemorph eyes-shut head %s, seed %d" % (kind, seed))
        H.write_obj(os.path.join(d, "truth.obj"), v, faces, "ground truth mesh (head_neutral topology)")
        json.dump({"kind": kind, "seed": seed, "expression": e, "filled": filled, "mm_per_unit": 10.0},
                  open(os.path.join(d, "case.json"), "w"))


def score(fm, rig, morphed, case_dir):
    s = json.loads(subprocess.check_output([
        fm, "score", "--json", "--prototype", rig, "--morphed", morphed,
        "--target", os.path.join(case_dir, "target.obj"),
        "--correspondence", os.path.join(H.SHARED, "prototype_5k_correspondence.csv"),
        "--truth-mesh", os.path.join(case_dir, "truth.obj"), "--face-part-vertices", str(H.FACE_PART),
        "--mm-per-unit", "10"]))
    r = s["region_mean_mm"]
    return {"face": s["face_part_mean_mm"], "whole": s["all_mean_mm"], "lids": [r[n] for n in LIDS]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", choices=sorted(SEEDS), default="test")
    ap.add_argument("--out", default=os.path.join(H.ROOT, "target", "eyes_shut"))
    ap.add_argument("--flags", default="", help="extra flags for facemorph fit")
    ap.add_argument("--label", default="default")
    ap.add_argument("--only", default="", help="comma-separated kinds to fit (default all)")
    a = ap.parse_args()
    H.in_venv(__file__)
    import numpy as np
    import trimesh

    fm, build = H.release_build()
    base = os.path.join(os.path.abspath(a.out), a.set)
    os.makedirs(base, exist_ok=True)
    rig = os.path.join(base, "ict.rig.json")
    subprocess.check_call([fm, "rig", "--mesh", os.path.join(H.SHARED, "prototype_5k.obj"), "--landmarks",
                           os.path.join(H.SHARED, "landmarks68.csv"), "--vertex-column", "prototype_vertex",
                           "--out", rig], stdout=subprocess.DEVNULL)
    print("| draw | case | ours face | ours whole | upper lids L / R | lower lids L / R | overlay face | eyes | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for seed in SEEDS[a.set]:
        cases = os.path.join(base, "cases", str(seed))
        if not os.path.exists(os.path.join(cases, list(KINDS)[-1], "case.json")):
            make_cases(np, trimesh, cases, seed)
        for kind in KINDS:
            if a.only and kind not in a.only.split(","):
                continue
            cd = os.path.join(cases, kind)
            fit_dir = os.path.join(base, "fits", a.label, str(seed), kind)
            secs = H.run_ours(fm, rig, cd, fit_dir, a.flags, build)
            if secs is None:
                print("| %d | %s | refused |" % (seed, kind))
                continue
            ours = score(fm, rig, os.path.join(fit_dir, "morphed.obj"), cd)
            overlay = score(fm, rig, os.path.join(fit_dir, "placed_prototype.obj"), cd)
            eyes = json.load(open(os.path.join(fit_dir, "report.json"))).get("eyes")
            said = "-" if not eyes else ("shut %.2f / %.2f" % tuple(eyes["kept"]) if any(eyes["kept"]) else "tried, open kept")
            l = ours["lids"]
            print("| %d | %s | %.2f | %.2f | %.2f / %.2f | %.2f / %.2f | %.2f | %s | %.1f |" % (
                seed, kind, ours["face"], ours["whole"], l[0], l[1], l[2], l[3], overlay["face"], said, secs))
            sys.stdout.flush()
            rows.append({"seed": seed, "kind": kind, "ours": ours, "overlay": overlay, "eyes": eyes, "seconds": secs})
    print()
    print("| kinds | heads | face mean | face median | whole mean | upper lids mean | lower lids mean |")
    print("|---|---|---|---|---|---|---|")
    groups = [("eyes shut or closing (all but the open ones)", lambda k: not k.startswith("open")),
              ("eyes open", lambda k: k.startswith("open"))]
    for name, pick in groups:
        g = [r for r in rows if pick(r["kind"])]
        if not g:
            continue
        m = lambda xs: float(np.mean(xs))
        print("| %s | %d | %.3f | %.3f | %.3f | %.2f | %.2f |" % (
            name, len(g), m([r["ours"]["face"] for r in g]), float(np.median([r["ours"]["face"] for r in g])),
            m([r["ours"]["whole"] for r in g]), m([x for r in g for x in r["ours"]["lids"][:2]]),
            m([x for r in g for x in r["ours"]["lids"][2:]])))
    json.dump(rows, open(os.path.join(base, a.label + ".json"), "w"), indent=1)


if __name__ == "__main__":
    main()
