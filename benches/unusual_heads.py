#!/usr/bin/env python3
"""Unusual heads: ICT heads drawn fresh (seed 555 unless --seed) in ways the held-out sets
(benches/heldout.py) do not draw, to find where the fit breaks rather than to tune it:
wide identities with a smile or the jaw open, the jaw fully open, six strong expressions,
0.8 mm of noise with 25 holes of 8 mm, the crown not captured (the top 8% of the height
gone), tilted by 25 degrees, in inches and moved, without the neck (cut 30% up the
height), a wide head's front half, a head without 40% of its width on one side
(session 18), the head turned 20 degrees on its neck, bowed 15 and rolled 12, the eyes' and
mouth's holes filled as a scan has them, the jaw open 0.6 with those holes filled, and
the held-out sets' smile at 4/7 and 10/7 of its strength (session 25), the eyes shut
and the brows raised (session 28), and three heads outside the modes' span, since the
tool is for heads no model drew (session 29): 12 smooth bumps and dents, the head 10% narrower and 10% longer, and the chin shifted 4 mm to
one side; and two things real scans carry (session 30): shoulders below the neck, short
hair over the cranium (the truth the skin under it), and the hair cut away from such a scan. Every case is fitted with `facemorph fit`
defaults and no flags, scored like the held-out sets (ICT's face part and the whole
head, mm), beside the prototype as overlaid and the peer (trimesh's nricp_amberg).

    python3 benches/unusual_heads.py [--seed N] [--out DIR] [--flags "FIT FLAGS"] [--no-peer] [--only KINDS] [--bare]

Never tune on these: they exist to catch failures (a refusal, a head taken upside down),
each of which is then understood and fixed for every head. Needs ../shared and the
peer's venv (heldout.py makes it); never run in CI.
"""
import argparse
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import heldout as H  # noqa: E402

KINDS = ["wide_smile", "wide_jaw", "jaw_1.0", "expression_strong", "heavy_noise", "crown_missing", "tilted_25",
         "inches_moved", "no_neck", "wide_front_half", "side_missing", "neck_turned", "head_bowed", "head_rolled", "holes_filled", "open_mouth_filled",
         "smile_weak", "smile_strong", "eyes_closed", "brows_raised", "bumps", "narrow_long", "chin_shifted",
         "shoulders", "hair", "hair_cut"]
# The head turned on its neck (session 25): (axis, degrees) of the turn above the neck's top, blended
# to none over the neck, as a sitter who does not face the scanner square.
NECK_TURNS = {"neck_turned": ((0.0, 1.0, 0.0), 20.0), "head_bowed": ((1.0, 0.0, 0.0), 15.0),
              "head_rolled": ((0.0, 0.0, 1.0), 12.0)}
SMILE = {"mouthSmile_L": 0.7, "mouthSmile_R": 0.7, "cheekSquint_L": 0.3, "cheekSquint_R": 0.3}


def boundary_loops(faces):
    """The mesh's boundary loops (vertex indices, in the faces' winding)."""
    edges = set()
    for f in faces:
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            edges.add((int(a), int(b)))
    after = {a: b for (a, b) in edges if (b, a) not in edges}
    loops, seen = [], set()
    for start in after:
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = after[v]
        loops.append(loop)
    return loops


def fill_holes(np, v, faces, bulge, rings=4):
    """Every boundary loop but the lowest (the neck's) capped by `rings` rings shrinking
    to its centre, bulging along +z by `bulge` times the loop's mean radius (an eyeball,
    or an open mouth's filling set back into it), as a scan has no holes there."""
    loops = sorted(boundary_loops(faces), key=lambda l: v[l][:, 1].mean())
    verts, tris = list(v), [list(f) for f in faces]
    for loop in loops[1:]:
        p = v[loop]
        c = p.mean(axis=0)
        r = np.linalg.norm(p - c, axis=1).mean()
        prev, n = loop, len(loop)
        for k in range(1, rings + 1):
            s = 1.0 - k / (rings + 1)
            ring = list(range(len(verts), len(verts) + n))
            verts.extend(c + s * (q - c) + np.array([0.0, 0.0, bulge * r * (1 - s * s)]) for q in p)
            for i in range(n):
                a, b, a2, b2 = prev[i], prev[(i + 1) % n], ring[i], ring[(i + 1) % n]
                tris += [[b, a, a2], [b, a2, b2]]
            prev = ring
        verts.append(c + np.array([0.0, 0.0, bulge * r]))
        tris += [[prev[(i + 1) % n], prev[i], len(verts) - 1] for i in range(n)]
    return np.array(verts), np.array(tris)


def turn_on_neck(np, v, axis, degrees):
    """The head turned by `degrees` about `axis` through a pivot at the skull's base (ICT's frame,
    cm: 6 below the eyes' level, 1.5 behind the ears' line), all of it above the pivot's height and
    none of it at the neck's foot, smoothly between, so the neck bends and the head stays rigid."""
    pivot = np.array([0.0, -6.0, -1.5])
    lo, top = v[:, 1].min() + 2.0, pivot[1] - 1.0
    t = np.clip((v[:, 1] - lo) / (top - lo), 0.0, 1.0)
    w = t * t * (3.0 - 2.0 * t)
    out = np.empty_like(v)
    for i, (p, wi) in enumerate(zip(v, w)):
        out[i] = pivot + H.rotation(np, axis, degrees * wi) @ (p - pivot)
    return out


def vertex_normals(np, v, faces):
    """Area-weighted unit vertex normals."""
    n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    out = np.zeros_like(v)
    for k in range(3):
        np.add.at(out, faces[:, k], n)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)


def out_of_span(np, rng, v, faces, kind):
    """A head no mix of the modes makes (ICT's frame, cm), its vertices keeping their
    identity, so the ground truth is the changed head itself. `bumps`: 12 Gaussian bumps
    and dents (1.5-4 mm high, 2.5-4 cm wide), each moving the head along the normal at its
    centre (a random vertex), so that thin parts (the lips, the eyelids) move as a whole
    rather than into each other; `narrow_long`: 10% narrower and 10% taller about the
    head's centre; `chin_shifted`: the lower face moved 4 mm towards +x, most at the chin
    (a Gaussian 4 cm wide about it)."""
    if kind == "bumps":
        normals = vertex_normals(np, v, faces)
        out = v.copy()
        for c in rng.choice(len(v), size=12, replace=False):
            height = rng.uniform(0.15, 0.4) * rng.choice([-1.0, 1.0])
            width = rng.uniform(2.5, 4.0)
            w = np.exp(-0.5 * (np.linalg.norm(v - v[c], axis=1) / width) ** 2)
            out += height * w[:, None] * normals[c]
        return out
    if kind == "narrow_long":
        c = 0.5 * (v.min(axis=0) + v.max(axis=0))
        return c + (v - c) * np.array([0.9, 1.1, 1.0])
    # chin_shifted: the chin is the face's lowest point in front of the neck.
    front = v[:, 2] > np.percentile(v[:, 2], 90)
    chin = v[front][np.argmin(v[front][:, 1])]
    w = np.exp(-0.5 * (np.linalg.norm(v - chin, axis=1) / 4.0) ** 2)
    return v + 0.4 * w[:, None] * np.array([1.0, 0.0, 0.0])


def smoothstep(np, t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def add_shoulders(np, v, faces):
    """What a bust scan carries below the head (ICT's frame, cm): the neck's open foot
    carried on by 8 rings flaring to shoulders 38 cm across and 22 deep, 6 cm lower,
    then 4 rings straight down 12 cm more, open at the bottom. No prototype vertex
    belongs there."""
    loop = sorted(boundary_loops(faces), key=lambda l: v[l][:, 1].mean())[0]
    p = v[loop]
    c = p.mean(axis=0)
    phi = np.arctan2(p[:, 2] - c[2], p[:, 0] - c[0])
    ellipse_x, ellipse_z = c[0] + 19.0 * np.cos(phi), c[2] - 2.0 + 11.0 * np.sin(phi)
    rings = []
    for k in range(1, 9):
        s = smoothstep(np, k / 8.0)
        q = p.copy()
        q[:, 0] += s * (ellipse_x - p[:, 0])
        q[:, 2] += s * (ellipse_z - p[:, 2])
        q[:, 1] -= k / 8.0 + 5.0 * s
        rings.append(q)
    for k in range(1, 5):
        q = rings[7].copy()
        q[:, 1] -= 3.0 * k
        rings.append(q)
    verts, tris, prev, n = list(v), [list(f) for f in faces], loop, len(loop)
    for q in rings:
        ring = list(range(len(verts), len(verts) + n))
        verts.extend(q)
        for i in range(n):
            a, b, a2, b2 = prev[i], prev[(i + 1) % n], ring[i], ring[(i + 1) % n]
            tris += [[b, a, a2], [b, a2, b2]]
        prev = ring
    return np.array(verts), np.array(tris)


def hair_share(np, v):
    """How much of a short haircut covers each vertex (ICT's frame, cm): none below a
    hairline 9.5 cm up the forehead, 5.5 over the ears and 4 below the eyes' level at
    the nape, all of it 2 cm above, smoothly between."""
    hairline = np.interp(v[:, 2], [-6.0, 0.0, 6.0], [-4.0, 5.5, 9.5])
    return smoothstep(np, (v[:, 1] - hairline) / 2.0)


def add_hair(np, rng, v, faces):
    """Short hair over the cranium, as a scanner sees it: the skin moved out along its
    (smoothed) normal by 1.3 cm, give or take 30 smooth tufts of up to 3 mm, where
    `hair_share` says. The ground truth stays the skin, which the scan does not show
    under the hair."""
    normals = vertex_normals(np, v, faces)
    for _ in range(3):
        acc = np.zeros_like(normals)
        for k in range(3):
            np.add.at(acc, faces[:, k], normals[faces].sum(axis=1))
        normals = acc / np.linalg.norm(acc, axis=1, keepdims=True)
    w = hair_share(np, v)
    tufts = np.zeros(len(v))
    for c in rng.choice(len(v), size=30, replace=False):
        tufts += rng.uniform(-0.3, 0.3) * np.exp(-0.5 * (np.linalg.norm(v - v[c], axis=1) / 3.0) ** 2)
    return v + (w * (1.3 + tufts))[:, None] * normals


def make_case(np, rng, base, faces, ident, expr, names, kind):
    """(target vertices, target faces, truth vertices, mm per unit, the head as drawn) for
    one kind: the last is the head before anything was added, cut, covered or changed
    beyond the modes' span, moved as the truth is."""
    ex = {n: i for i, n in enumerate(names)}
    sigma = {"wide_smile": 1.8, "wide_front_half": 1.8, "wide_jaw": 1.5}.get(kind, 1.0)
    v = base + np.tensordot(rng.normal(0.0, sigma, len(ident)), ident, axes=1)
    e = {}
    if kind == "wide_smile":
        e = SMILE
    elif kind in ("smile_weak", "smile_strong"):
        x = 4.0 / 7.0 if kind == "smile_weak" else 10.0 / 7.0
        e = {n: x * w for n, w in SMILE.items()}
    elif kind == "wide_jaw":
        e = {"jawOpen": 0.6}
    elif kind == "jaw_1.0":
        e = {"jawOpen": 1.0}
    elif kind == "open_mouth_filled":
        e = {"jawOpen": 0.6}
    elif kind == "eyes_closed":  # many scans are taken with the eyes shut
        e = {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}
    elif kind == "brows_raised":
        e = {n: 1.0 for n in ("browInnerUp_L", "browInnerUp_R", "browOuterUp_L", "browOuterUp_R")}
    elif kind == "expression_strong":
        e = {str(n): float(rng.uniform(0.6, 1.0)) for n in rng.choice(names, size=6, replace=False)}
    for n, x in e.items():
        v = v + x * expr[ex[n]]
    if kind in NECK_TURNS:
        v = turn_on_neck(np, v, *NECK_TURNS[kind])
    drawn = v  # before a change no mix of the modes makes
    if kind in ("bumps", "narrow_long", "chin_shifted"):
        v = out_of_span(np, rng, v, faces, kind)
    scale, rot, shift = 1.0, np.eye(3), np.zeros(3)
    if kind == "tilted_25":
        rot = H.rotation(np, rng.normal(size=3), 25.0)
    elif kind == "inches_moved":
        scale, shift = 1 / 2.54, rng.uniform(-20, 20, 3)
    truth = scale * v @ rot.T + shift
    drawn = scale * drawn @ rot.T + shift
    tv, tf = truth, faces
    lo, hi = v.min(axis=0), v.max(axis=0)
    keep = None
    if kind == "heavy_noise":
        tv = truth + rng.normal(0.0, 0.08, truth.shape)
        centres = rng.choice(H.FACE_PART, size=25, replace=False)
        d = np.linalg.norm(truth[:, None, :] - truth[centres][None, :, :], axis=2).min(axis=1)
        keep = ~(d < 0.4)[faces].any(axis=1)
    elif kind == "crown_missing":
        keep = (v[faces][:, :, 1] < hi[1] - 0.08 * (hi[1] - lo[1])).all(axis=1)
    elif kind == "no_neck":
        keep = (v[faces][:, :, 1] > lo[1] + 0.30 * (hi[1] - lo[1])).all(axis=1)
    elif kind == "wide_front_half":
        keep = (v[faces][:, :, 2] > 0.5 * (lo[2] + hi[2])).all(axis=1)
    elif kind == "hair_cut":  # the hair cut away from the scan, as README advises
        keep = (hair_share(np, v)[faces] < 0.01).all(axis=1)
    elif kind == "side_missing":
        keep = (v[faces][:, :, 0] > lo[0] + 0.4 * (hi[0] - lo[0])).all(axis=1)
    if keep is not None:
        tv, tf = H.compact(np, tv, faces[keep])
    if kind in ("holes_filled", "open_mouth_filled"):
        tv, tf = fill_holes(np, tv, faces, 0.25 if kind == "holes_filled" else -0.3)
    elif kind == "shoulders":
        tv, tf = add_shoulders(np, tv, faces)
    elif kind == "hair":
        tv = add_hair(np, rng, tv, faces)
    return tv, tf, truth, 10.0 / scale, drawn


def bare_fit(fm, rig, case_dir, drawn, faces, mm, flags, build):
    """The kind's head as drawn (`make_case`), as the target and as its own truth,
    fitted and scored: the face and whole-head cells, for what the kind's change costs."""
    d = os.path.join(case_dir, "bare")
    os.makedirs(d, exist_ok=True)
    for name in ("target.obj", "truth.obj"):
        H.write_obj(os.path.join(d, name), drawn, faces, "the unusual head's draw, unchanged")
    if H.run_ours(fm, rig, d, os.path.join(d, "fit"), flags, build) is None:
        return ["refused", ""]
    s = H.score(fm, rig, os.path.join(d, "fit", "morphed.obj"), d, mm)
    return ["%.2f" % s["face"], "%.2f" % s["whole"]]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=555)
    ap.add_argument("--out", default=os.path.join(H.ROOT, "target", "unusual"))
    ap.add_argument("--flags", default="", help="extra flags for facemorph fit")
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--only", default="", help="comma-separated kinds to fit (the others are still drawn, "
                    "so each kind's head is the same)")
    ap.add_argument("--bare", action="store_true", help="also fit each kind's head as drawn, before it was "
                    "changed, cut, covered or added to, for what the change costs")
    a = ap.parse_args()
    H.in_venv(__file__)
    import numpy as np
    import trimesh

    fm, build = H.release_build()
    out = os.path.join(os.path.abspath(a.out), str(a.seed))
    os.makedirs(out, exist_ok=True)
    rig = os.path.join(out, "ict.rig.json")
    subprocess.check_call([fm, "rig", "--mesh", os.path.join(H.SHARED, "prototype_5k.obj"), "--landmarks",
                           os.path.join(H.SHARED, "landmarks68.csv"), "--vertex-column", "prototype_vertex",
                           "--out", rig], stdout=subprocess.DEVNULL)
    rng = np.random.default_rng(a.seed)
    neutral = trimesh.load(os.path.join(H.SHARED, "head_neutral.obj"), process=False)
    base, faces = np.asarray(neutral.vertices, float), np.asarray(neutral.faces)
    ident, expr, names = H.load_modes(np)
    bare_cols = (" bare face | bare whole |", "---|---|") if a.bare else ("", "")
    print("| case | tris | ours face | ours whole | overlay face | peer face | peer whole |%s ours s | axes |"
          % bare_cols[0])
    print("|---|---|---|---|---|---|---|%s---|---|" % bare_cols[1])
    for kind in KINDS:
        tv, tf, truth, mm, drawn = make_case(np, rng, base, faces, ident, expr, names, kind)
        if a.only and kind not in a.only.split(","):
            continue
        d = os.path.join(out, kind)
        os.makedirs(d, exist_ok=True)
        H.write_obj(os.path.join(d, "target.obj"), tv, tf, "facemorph unusual head %s, seed %d" % (kind, a.seed))
        H.write_obj(os.path.join(d, "truth.obj"), truth, faces, "ground truth mesh (head_neutral topology)")
        fit_dir = os.path.join(d, "fit")
        secs = H.run_ours(fm, rig, d, fit_dir, a.flags, build)
        cells = [kind, str(len(tf))]
        if secs is None:
            why = open(os.path.join(fit_dir, "error.txt")).read().strip().splitlines()[-1]
            cells += ["refused", "", "", "", "", "", why[:160]]
        else:
            ours = H.score(fm, rig, os.path.join(fit_dir, "morphed.obj"), d, mm)
            overlay = H.score(fm, rig, os.path.join(fit_dir, "placed_prototype.obj"), d, mm)
            report = json.load(open(os.path.join(fit_dir, "report.json")))
            axes = report.get("target_axes") or {}
            cells += ["%.2f" % ours["face"], "%.2f" % ours["whole"], "%.2f" % overlay["face"]]
            if a.no_peer:
                cells += ["-", "-"]
            else:
                p = H.run_peer(np, trimesh, d, os.path.join(d, "peer.obj"))
                try:
                    s = H.score(fm, rig, os.path.join(d, "peer.obj"), d, mm, quiet=True) if p["ok"] else None
                except subprocess.CalledProcessError:  # its output is not a mesh (vertices collapsed)
                    s = None
                cells += ["%.2f" % s["face"], "%.2f" % s["whole"]] if s else ["fails", "fails"]
            if a.bare:
                cells += bare_fit(fm, rig, d, drawn, faces, mm, a.flags, build)
            tried = len(axes.get("trials", []))
            cells += ["%.1f" % secs, "up %s front %s%s" % (axes.get("up"), axes.get("front"),
                                                            ", %d ways tried" % tried if tried else "")]
        print("| " + " | ".join(cells) + " |")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
