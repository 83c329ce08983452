#!/usr/bin/env python3
"""The held-out evaluation (DESIGN §6): ICT heads drawn fresh from the identity and
expression modes, in a *tune* set (seed 71, the only one defaults are chosen on) and a
*test* set (seed 1009, reported), each with the same 17 kinds of case: identities at
sigma 1 and 1.8, a smile, the jaw open 0.3 and 0.6, another expression, noise with holes,
the front half only, mm and moved, m and tilted, tilted, remeshed coarser and finer, and
the face only (the front quarter of its depth).

Every case is fitted with `facemorph fit` (prototype_5k rigged from landmarks68.csv) and
scored with `facemorph score` against the ground truth, on ICT's face part (prototype
vertices whose ground-truth triangle has all corners below vertex 9409) and on the whole
head, beside the baselines the fit writes (the GA's RBF morph before the dense stage, the
prototype as overlaid) and the peer, trimesh's nricp_amberg with its defaults, run on the
same target file as a user would; with --peer-from-overlay, also the peer started from our
fit's overlay, so that the two dense stages start alike (the prototype's own frame is the
generator's, which favours a start from it on these heads).

    python3 benches/heldout.py [--set test|tune] [--out DIR] [--flags "FIT FLAGS"] [--label NAME] [--no-peer]
                               [--peer-from-overlay]
    python3 benches/heldout.py --seed N ...   # a fresh draw of the same kinds, nobody's tune or test set

`--seed N` draws the 17 kinds with a seed of your own, into DIR/seed-N: heads that no
default was chosen on and no report has shown, to check that the test set's figures are
not its luck.

Cases, fits and peer results are kept under DIR (default target/heldout) and reused;
a fit is redone when its flags or the facemorph build differ (each label has its own
folder; the build is the binary's SHA-256, so any rebuild refits). Prints a table
per case, the partial scans' face part split into what they cover and the rest, and the
median, p95 and worst over the set, and writes DIR/SET/LABEL.json.
Needs ../shared; installs trimesh into target/peer-venv the first time; never run in CI.
"""
import argparse
import json
import os
import shlex
import subprocess
import sys
import time
import venv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(ROOT, "..", "shared", "data", "ict-facekit")
VENV = os.path.join(ROOT, "target", "peer-venv")
# tune2 … tune20 are more tune heads (the same kinds, other draws), for choices that one
# head per kind cannot decide; never reported.
SEEDS = {"tune": 71, "tune2": 72, "tune3": 73, "tune4": 74, "tune5": 75, "tune6": 76, "tune7": 77, "tune8": 78,
         "tune9": 79, "tune10": 80, "tune11": 81, "tune12": 82, "tune13": 83, "tune14": 84, "tune15": 85,
         "tune16": 86, "tune17": 87, "tune18": 88, "tune19": 89, "tune20": 90,
         "test": 1009}
FACE_PART = 9409


def ensure_venv():
    py = os.path.join(VENV, "bin", "python")
    marker = os.path.join(VENV, "heldout-ready")
    if not os.path.exists(py):
        venv.create(VENV, with_pip=True)
    if not os.path.exists(marker):
        subprocess.check_call([py, "-m", "pip", "install", "-q", "trimesh==5.2.5", "numpy", "scipy", "rtree",
                               "fast-simplification"])
        open(marker, "w").write("trimesh 5.2.5, numpy, scipy, rtree, fast-simplification\n")
    return py


# --- cases -------------------------------------------------------------------------

def load_modes(np):
    n = 11248
    ident = np.fromfile(os.path.join(SHARED, "identity_modes.f32"), dtype="<f4").reshape(-1, n, 3)
    expr = np.fromfile(os.path.join(SHARED, "expression_modes.f32"), dtype="<f4").reshape(-1, n, 3)
    names = json.load(open(os.path.join(SHARED, "modes.json")))["expression_modes"]["names"]
    return ident.astype(np.float64), expr.astype(np.float64), names


def rotation(np, axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(deg)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def compact(np, verts, faces):
    used = np.unique(faces)
    remap = -np.ones(len(verts), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return verts[used], remap[faces]


def write_obj(path, verts, faces, comment):
    with open(path, "w") as f:
        f.write("# %s\n" % comment)
        for v in verts:
            f.write("v %.7f %.7f %.7f\n" % (v[0], v[1], v[2]))
        for t in faces:
            f.write("f %d %d %d\n" % (t[0] + 1, t[1] + 1, t[2] + 1))


KINDS = ["identity_a", "identity_b", "identity_c", "wide_a", "wide_b", "smile", "jaw_0.3", "jaw_0.6",
         "expression", "noise_holes", "front_half", "mm_moved", "m_tilted", "tilted", "remesh_coarse",
         "remesh_fine", "face_only"]


# A face scan's up cannot be told from its shape (its rim marks no neck), so it is given,
# as a user had to before session 17; without the flags `fit` now lays the prototype over
# the scan each way and takes the same axes (+y, +z) on every draw's face scan.
CASE_FLAGS = {"face_only": "--up +y --front +z"}


def make_cases(np, trimesh, out, seed):
    """Writes DIR/NAME/{target,truth}.obj and case.json for every kind; returns the list."""
    import fast_simplification

    rng = np.random.default_rng(seed)
    neutral = trimesh.load(os.path.join(SHARED, "head_neutral.obj"), process=False)
    base, faces = np.asarray(neutral.vertices, float), np.asarray(neutral.faces)
    ident, expr, names = load_modes(np)
    ex = {n: i for i, n in enumerate(names)}
    cases = []
    for kind in KINDS:
        sigma = 1.8 if kind.startswith("wide") else 1.0
        w = rng.normal(0.0, sigma, len(ident))
        v = base + np.tensordot(w, ident, axes=1)
        expression = {}
        if kind == "smile":
            expression = {"mouthSmile_L": 0.7, "mouthSmile_R": 0.7, "cheekSquint_L": 0.3, "cheekSquint_R": 0.3}
        elif kind.startswith("jaw"):
            expression = {"jawOpen": float(kind.split("_")[1])}
        elif kind == "expression":
            pool = ["browInnerUp_L", "browInnerUp_R", "mouthFunnel", "mouthPucker", "mouthFrown_L", "mouthFrown_R",
                    "eyeBlink_L", "eyeBlink_R", "cheekPuff_L", "cheekPuff_R", "noseSneer_L", "noseSneer_R",
                    "mouthStretch_L", "mouthStretch_R", "browDown_L", "browDown_R"]
            for name in rng.choice(pool, size=4, replace=False):
                expression[str(name)] = float(rng.uniform(0.3, 0.8))
        for name, e in expression.items():
            v = v + e * expr[ex[name]]
        # Similarity into the case's units and pose: p -> s R p + t.
        scale, rot, shift = 1.0, np.eye(3), np.zeros(3)
        if kind == "mm_moved":
            scale, shift = 10.0, rng.uniform(-300, 300, 3)
        elif kind == "m_tilted":
            scale, rot = 0.01, rotation(np, rng.normal(size=3), 10.0)
            shift = rng.uniform(-0.5, 0.5, 3)
        elif kind == "tilted":
            rot = rotation(np, rng.normal(size=3), 10.0)
        truth = scale * v @ rot.T + shift
        tv, tf = truth, faces
        if kind == "noise_holes":
            tv = truth + rng.normal(0.0, 0.04 * scale, truth.shape)
            centres = rng.choice(FACE_PART, size=12, replace=False)
            d = np.linalg.norm(truth[:, None, :] - truth[centres][None, :, :], axis=2).min(axis=1)
            gone = d < 0.3 * scale
            tf = faces[~gone[faces].any(axis=1)]
            tv, tf = compact(np, tv, tf)
        elif kind == "front_half":
            zmid = 0.5 * (v[:, 2].min() + v[:, 2].max())
            tf = faces[(v[faces][:, :, 2] > zmid).all(axis=1)]
            tv, tf = compact(np, tv, tf)
        elif kind == "face_only":
            # A face scan: the front quarter of the head's depth (no top, sides or back).
            zcut = v[:, 2].max() - 0.25 * (v[:, 2].max() - v[:, 2].min())
            tf = faces[(v[faces][:, :, 2] > zcut).all(axis=1)]
            tv, tf = compact(np, tv, tf)
        elif kind == "remesh_coarse":
            tv, tf = fast_simplification.simplify(truth, faces.astype(np.int32), target_reduction=1 - 6000 / len(faces))
        elif kind == "remesh_fine":
            tv, tf = trimesh.remesh.subdivide_to_size(truth, faces, max_edge=0.25 * scale)
        name = "%s" % kind
        d = os.path.join(out, name)
        os.makedirs(d, exist_ok=True)
        write_obj(os.path.join(d, "target.obj"), tv, tf, "facemorph heldout case %s, seed %d" % (kind, seed))
        write_obj(os.path.join(d, "truth.obj"), truth, faces, "ground truth mesh (head_neutral topology)")
        meta = {"name": name, "kind": kind, "seed": seed, "sigma": sigma, "expression": expression,
                "mm_per_unit": 10.0 / scale, "triangles": int(len(tf)), "identity_weights": w.tolist()}
        json.dump(meta, open(os.path.join(d, "case.json"), "w"))
        cases.append(meta)
    return cases


# --- fitting and scoring -----------------------------------------------------------

def score(fm, rig, morphed, case_dir, mm_per_unit, quiet=False):
    """ICT's face part and the whole head (mm) of `morphed`; `quiet` keeps score's message
    to itself where the mesh may not be one (the peer's output, collapsed in inches)."""
    s = json.loads(subprocess.check_output([
        fm, "score", "--json", "--prototype", rig, "--morphed", morphed,
        "--target", os.path.join(case_dir, "target.obj"),
        "--correspondence", os.path.join(SHARED, "prototype_5k_correspondence.csv"),
        "--truth-mesh", os.path.join(case_dir, "truth.obj"), "--face-part-vertices", str(FACE_PART),
        "--mm-per-unit", str(mm_per_unit)], stderr=subprocess.DEVNULL if quiet else None))
    c = s["face_part_coverage"]  # of a partial scan: the face part it covers, and the rest
    return {"face": s["face_part_mean_mm"], "face_p95": s["face_part_p95_mm"], "whole": s["all_mean_mm"],
            "whole_p95": s["all_p95_mm"], "landmarks": s["landmark_mean_mm"], "surface": s["surface_mean_mm"],
            "face_covered": c["covered_mean_mm"], "face_uncovered": c["uncovered_mean_mm"],
            "face_covered_share": c["covered"] / c["total"]}


def point_errors(np, trimesh, fit_dir, case_dir, mm_per_unit):
    """Mean distance (mm) of the fit's feature points from where they belong: all 49,
    and by group (the detected six, the ones the GA searched, the ones it held). A
    point at a rig vertex belongs at that vertex's ground truth; a detected point is
    centred where the detector found it on the prototype (between vertices), so it
    belongs at the ground truth of that surface point."""
    rig = json.load(open(os.path.join(fit_dir, "rig.json")))
    report = json.load(open(os.path.join(fit_dir, "report.json")))
    searched = set(report["searched"])
    points = json.load(open(os.path.join(fit_dir, "feature_points.json")))
    truth_v = np.loadtxt([l for l in open(os.path.join(case_dir, "truth.obj")) if l.startswith("v ")],
                         usecols=(1, 2, 3))
    truth_f = np.loadtxt([l for l in open(os.path.join(case_dir, "truth.obj")) if l.startswith("f ")],
                         usecols=(1, 2, 3), dtype=np.int64) - 1
    corr = np.loadtxt(os.path.join(SHARED, "prototype_5k_correspondence.csv"), delimiter=",", skiprows=1)

    def truth_of_vertex(v):
        row = corr[v]
        tri = truth_f[int(row[1])]
        return row[2] * truth_v[tri[0]] + row[3] * truth_v[tri[1]] + row[4] * truth_v[tri[2]]

    proto = trimesh.load(os.path.join(SHARED, "prototype_5k.obj"), process=False)
    groups = {"all": [], "detected": [], "searched": [], "held": []}
    for fp in rig["feature_points"]:
        gt = truth_of_vertex(fp["vertex"])
        if fp.get("detect") and fp["detect"] in report.get("prototype_detected", {}):
            q = np.asarray([report["prototype_detected"][fp["detect"]]])
            closest, _, tri = trimesh.proximity.closest_point(proto, q)
            corners = proto.faces[tri[0]]
            w = trimesh.triangles.points_to_barycentric(proto.vertices[corners][None], closest)[0]
            gt = sum(wi * truth_of_vertex(c) for wi, c in zip(w, corners))
        e = np.linalg.norm(np.asarray(points[fp["name"]]) - gt) * mm_per_unit
        group = "detected" if fp.get("detect") else ("searched" if fp["name"] in searched else "held")
        groups["all"].append(e)
        groups[group].append(e)
    return {k: float(np.mean(v)) if v else None for k, v in groups.items()}


def in_venv(script):
    """Re-runs `script` (a bench's __file__) with its arguments under the peer's venv,
    unless this is that run already."""
    if os.environ.get("HELDOUT_INNER") != "1":
        py = ensure_venv()
        os.execve(py, [py, os.path.abspath(script)] + sys.argv[1:], dict(os.environ, HELDOUT_INNER="1"))


def release_build():
    """Builds facemorph in release; its binary and that binary's build id."""
    subprocess.check_call(["cargo", "build", "--release", "--quiet"], cwd=ROOT)
    fm = os.path.join(ROOT, "target", "release", "facemorph")
    return fm, build_id(fm)


def build_id(fm):
    """The facemorph binary's SHA-256: a fit stamped with another was made by another build."""
    import hashlib
    return hashlib.sha256(open(fm, "rb").read()).hexdigest()


def file_id(path):
    """The file's SHA-256: kept fits and peer results are reused only for the same target."""
    import hashlib
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def run_ours(fm, rig, case_dir, fit_dir, flags, build):
    stamp = os.path.join(fit_dir, "flags.txt")
    made = flags + "\nbuild " + build + "\ntarget " + file_id(os.path.join(case_dir, "target.obj"))
    if os.path.exists(stamp) and open(stamp).read() == made and os.path.exists(os.path.join(fit_dir, "report.json")):
        return json.load(open(os.path.join(fit_dir, "report.json")))["timings_s"]["total"]
    os.makedirs(fit_dir, exist_ok=True)
    start = time.time()
    prototype = ["--prototype", rig] if rig else []  # None: the built-in head
    p = subprocess.run([fm, "fit"] + prototype + ["--target", os.path.join(case_dir, "target.obj"),
                        "--out", fit_dir] + shlex.split(flags), capture_output=True, text=True)
    secs = time.time() - start
    if p.returncode != 0:
        open(os.path.join(fit_dir, "error.txt"), "w").write(p.stderr)
        return None
    open(stamp, "w").write(made)
    if os.path.exists(os.path.join(fit_dir, "error.txt")):
        os.remove(os.path.join(fit_dir, "error.txt"))
    return secs


def run_peer(np, trimesh, case_dir, out_obj, source=None):
    """trimesh's nricp_amberg with its defaults onto the case's target, from `source` (an
    OBJ with the prototype's vertices and triangles; default the prototype where
    prototype_5k.obj has it, as a user would run it), its result kept as `out_obj`."""
    meta = out_obj + ".json"
    source = source or os.path.join(SHARED, "prototype_5k.obj")
    start_id = file_id(source)
    target_id = file_id(os.path.join(case_dir, "target.obj"))
    if os.path.exists(meta):
        r = json.load(open(meta))
        # Kept results from before the start's field were all from the prototype's.
        if r.get("start", start_id) == start_id and r.get("target") == target_id:
            return r
    proto = trimesh.load(source, process=False)
    target = trimesh.load(os.path.join(case_dir, "target.obj"), process=False)
    start = time.time()
    try:
        verts = trimesh.registration.nricp_amberg(proto.copy(), target.copy())
        trimesh.Trimesh(np.asarray(verts), proto.faces, process=False).export(out_obj)
        r = {"ok": True, "seconds": time.time() - start, "start": start_id, "target": target_id}
    except BaseException as e:  # MemoryError on metre-sized heads, among others
        r = {"ok": False, "seconds": time.time() - start, "start": start_id, "target": target_id,
             "error": "%s: %s" % (type(e).__name__, str(e)[:200])}
    json.dump(r, open(meta, "w"))
    return r


def summary(np, values):
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)])
    if len(v) == 0:
        return None
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "worst": float(v.max()), "n": len(v)}


def tessellation(np, trimesh, fm, rig, base, cases_dir, flags, label):
    """One surface at five tessellations, each fitted and scored against the same truth
    (fits kept per --label, like the sets', so a new label refits)."""
    build = build_id(fm)
    import fast_simplification

    src = os.path.join(cases_dir, "identity_a")
    truth = trimesh.load(os.path.join(src, "truth.obj"), process=False)
    v, f = np.asarray(truth.vertices), np.asarray(truth.faces)
    levels = [("decimated", fast_simplification.simplify(v, f.astype(np.int32), target_reduction=1 - 6000 / len(f)))]
    levels.append(("original", (v, f)))
    for k in range(1, 4):
        v, f = trimesh.remesh.subdivide(v, f)
        levels.append(("subdivided x%d" % k, (v, f)))
    print("| identity_a | triangles | face | face p95 | whole | seconds |")
    print("|---|---|---|---|---|---|")
    faces = []
    for name, (lv, lf) in levels:
        d = os.path.join(base, "tessellation", name.replace(" ", "_"))
        os.makedirs(d, exist_ok=True)
        write_obj(os.path.join(d, "target.obj"), lv, lf, "identity_a, %s" % name)
        os.link(os.path.join(src, "truth.obj"), os.path.join(d, "truth.obj")) if not os.path.exists(
            os.path.join(d, "truth.obj")) else None
        fit_dir = os.path.join(d, "fits", label)
        secs = run_ours(fm, rig, d, fit_dir, flags, build)
        if secs is None:
            why = open(os.path.join(fit_dir, "error.txt")).read().strip().splitlines()[-1]
            print("| %s | %d | refused: %s | | | |" % (name, len(lf), why.split(": ")[-1]))
            continue
        s = score(fm, rig, os.path.join(fit_dir, "morphed.obj"), d, 10.0)
        faces.append(s["face"])
        print("| %s | %d | %.2f | %.2f | %.2f | %.1f |" % (name, len(lf), s["face"], s["face_p95"], s["whole"], secs))
        sys.stdout.flush()
    print("\nspread of the face error over the tessellations: %.2f mm (%.2f to %.2f)" % (
        max(faces) - min(faces), min(faces), max(faces)))


def prepare_set(np, trimesh, fm, out, name, seed):
    """The set's folder under `out`, its cases (made once, from `seed`) and the ICT
    prototype's rig (made afresh by this build): (base, cases_dir, rig)."""
    base = os.path.join(os.path.abspath(out), name)
    cases_dir = os.path.join(base, "cases")
    os.makedirs(cases_dir, exist_ok=True)
    rig = os.path.join(base, "ict.rig.json")
    subprocess.check_call([fm, "rig", "--mesh", os.path.join(SHARED, "prototype_5k.obj"), "--landmarks",
                           os.path.join(SHARED, "landmarks68.csv"), "--vertex-column", "prototype_vertex",
                           "--out", rig], stdout=subprocess.DEVNULL)
    if not os.path.exists(os.path.join(cases_dir, KINDS[-1], "case.json")):
        make_cases(np, trimesh, cases_dir, seed)
    return base, cases_dir, rig


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", choices=sorted(SEEDS), default="test")
    ap.add_argument("--seed", type=int, help="instead of --set: a fresh draw with this seed, in DIR/seed-N")
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "heldout"))
    ap.add_argument("--flags", default="", help="extra flags for facemorph fit")
    ap.add_argument("--label", default="default")
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--only", default="", help="comma-separated kinds to run (default all)")
    ap.add_argument("--peer-from-overlay", action="store_true",
                    help="also run the peer from our fit's overlay (placed_prototype.obj) instead of the "
                         "prototype's own frame: the same algorithm from the same start as our dense stage")
    ap.add_argument("--tessellation", action="store_true",
                    help="instead: fit the set's identity_a decimated to 6k and subdivided 1-3 times (to 1.4M "
                         "triangles) and print how far apart the fits of one surface land")
    a = ap.parse_args()
    in_venv(__file__)
    import numpy as np
    import trimesh

    if a.seed is not None:
        named = [n for n, s in SEEDS.items() if s == a.seed]
        if named:
            sys.exit("--seed %d is the %s set's seed: use --set %s" % (a.seed, named[0], named[0]))
        a.set = "seed-%d" % a.seed
    seed = SEEDS.get(a.set, a.seed)
    fm, build = release_build()
    base, cases_dir, rig = prepare_set(np, trimesh, fm, a.out, a.set, seed)
    if a.tessellation:
        return tessellation(np, trimesh, fm, rig, base, cases_dir, a.flags, a.label)
    kinds = a.only.split(",") if a.only else KINDS
    rows = []
    print("| case | tris | ours face | ours p95 | ours whole | GA (paper) face | overlay face | peer face | peer whole "
          "| peer from our overlay: face | whole | points | ours s | peer s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for kind in kinds:
        cd = os.path.join(cases_dir, kind)
        meta = json.load(open(os.path.join(cd, "case.json")))
        mm = meta["mm_per_unit"]
        fit_dir = os.path.join(base, "fits", a.label, kind)
        flags = a.flags + " " + CASE_FLAGS[kind] if kind in CASE_FLAGS else a.flags
        secs = run_ours(fm, rig, cd, fit_dir, flags, build)
        row = {"case": kind, "triangles": meta["triangles"], "seconds": secs}
        if secs is not None:
            row["ours"] = score(fm, rig, os.path.join(fit_dir, "morphed.obj"), cd, mm)
            row["ga"] = score(fm, rig, os.path.join(fit_dir, "ga_morph.obj"), cd, mm)
            row["overlay"] = score(fm, rig, os.path.join(fit_dir, "placed_prototype.obj"), cd, mm)
            row["points"] = point_errors(np, trimesh, fit_dir, cd, mm)
        else:
            row["error"] = open(os.path.join(fit_dir, "error.txt")).read().strip().splitlines()[-1]
        peers = [] if a.no_peer else [("peer", os.path.join(base, "peer", kind + ".obj"), None)]
        if a.peer_from_overlay and secs is not None:
            peers.append(("peer_overlay", os.path.join(fit_dir, "peer_from_overlay.obj"),
                          os.path.join(fit_dir, "placed_prototype.obj")))
        for name, peer_obj, source in peers:
            os.makedirs(os.path.dirname(peer_obj), exist_ok=True)
            p = run_peer(np, trimesh, cd, peer_obj, source)
            row[name + "_seconds"] = p["seconds"]
            if p["ok"]:
                try:
                    row[name] = score(fm, rig, peer_obj, cd, mm, quiet=True)
                except subprocess.CalledProcessError:
                    row[name + "_error"] = "its output is not a mesh (vertices collapsed)"
            else:
                row[name + "_error"] = p["error"]
        rows.append(row)
        f = lambda m, k: ("%.2f" % row[m][k]) if m in row else "fails"
        g = lambda m, k, on: f(m, k) if on else "-"
        print("| %s | %d | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            kind, meta["triangles"], f("ours", "face"), f("ours", "face_p95"), f("ours", "whole"), f("ga", "face"),
            f("overlay", "face"), g("peer", "face", not a.no_peer), g("peer", "whole", not a.no_peer),
            g("peer_overlay", "face", a.peer_from_overlay), g("peer_overlay", "whole", a.peer_from_overlay),
            "%.2f" % row["points"]["all"] if "points" in row else "-", "%.1f" % secs if secs else "-",
            "%.1f" % row["peer_seconds"] if "peer_seconds" in row else "-"))
        sys.stdout.flush()
    partial = [r for r in rows if "ours" in r and r["ours"].get("face_covered_share", 1.0) < 0.99]
    if partial:
        print()
        print("| partial case | face part covered | ours there | ours, the rest | peer there | peer, the rest |")
        print("|---|---|---|---|---|---|")
        for r in partial:
            o, p = r["ours"], r.get("peer")
            cell = lambda m, k: "%.2f" % m[k] if m and m.get(k) is not None else "-"
            print("| %s | %.0f%% | %s | %s | %s | %s |" % (r["case"], 100 * o["face_covered_share"], cell(o, "face_covered"),
                                                          cell(o, "face_uncovered"), cell(p, "face_covered"),
                                                          cell(p, "face_uncovered")))
    print()
    print("| over %d cases (%s set) | metric | median | p95 | worst | cases |" % (len(rows), a.set))
    print("|---|---|---|---|---|---|")
    out = {"set": a.set, "seed": seed, "flags": a.flags, "rows": rows, "summary": {}}
    for method in ["ours", "ga", "overlay", "peer", "peer_overlay"]:
        for metric in ["face", "face_p95", "whole", "landmarks", "surface"]:
            s = summary(np, [r[method][metric] for r in rows if method in r])
            out["summary"]["%s.%s" % (method, metric)] = s
            if s:
                print("| %s | %s | %.2f | %.2f | %.2f | %d |" % (method, metric, s["median"], s["p95"], s["worst"], s["n"]))
    for name, key in [("ours", "seconds"), ("peer", "peer_seconds")]:
        s = summary(np, [r.get(key) for r in rows])
        if s:
            print("| %s | seconds | %.1f | %.1f | %.1f | %d |" % (name, s["median"], s["p95"], s["worst"], s["n"]))
    for peer, which in [("peer", "the peer"), ("peer_overlay", "the peer from our overlay")]:
        wins = [r for r in rows if "ours" in r and peer in r]
        if wins:
            print("\nours better than %s: on face %d, on the whole head %d, of %d cases where both ran; "
                  "it failed on %d" % (which, sum(r["ours"]["face"] < r[peer]["face"] for r in wins),
                                       sum(r["ours"]["whole"] < r[peer]["whole"] for r in wins), len(wins),
                                       sum(peer + "_error" in r for r in rows)))
    for g in ["all", "detected", "searched", "held"]:
        s = summary(np, [r["points"][g] for r in rows if "points" in r])
        if s:
            print("| points: %s | mean error | %.2f | %.2f | %.2f | %d |" % (g, s["median"], s["p95"], s["worst"], s["n"]))
    worse = [r["case"] for r in rows if "ours" in r and r["ours"]["face"] > r["overlay"]["face"]]
    print("ours worse than the overlay on face: %s" % (", ".join(worse) or "none"))
    json.dump(out, open(os.path.join(base, a.label + ".json"), "w"), indent=1)


if __name__ == "__main__":
    main()
