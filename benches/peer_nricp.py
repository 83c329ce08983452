#!/usr/bin/env python3
"""Peer baseline: trimesh's non-rigid ICP (nricp_amberg, and nricp_sumner) fitting the ICT
prototype onto the 8 identity targets, and a default `facemorph fit` of each, in one run,
scored by `facemorph score` the same way; prints both times per target and how many
targets ours fitted faster than nricp_amberg.

Installs trimesh 5.2.5 (with numpy, scipy, rtree) into a virtual environment under
target/peer-venv the first time; never run in CI. PEER_METHODS=amberg skips nricp_sumner.

    python3 benches/peer_nricp.py [OUT_DIR]
"""
import json
import os
import subprocess
import sys
import time
import venv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(ROOT, "..", "shared", "data", "ict-facekit")
VENV = os.path.join(ROOT, "target", "peer-venv")


def ensure_venv():
    py = os.path.join(VENV, "bin", "python")
    if not os.path.exists(py):
        venv.create(VENV, with_pip=True)
        subprocess.check_call([py, "-m", "pip", "install", "-q", "trimesh==5.2.5", "numpy", "scipy", "rtree"])
    return py


def main():
    out = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "target", "peer-nricp"))
    os.makedirs(out, exist_ok=True)
    py = ensure_venv()
    if os.environ.get("PEER_INNER") != "1":
        env = dict(os.environ, PEER_INNER="1")
        sys.exit(subprocess.call([py, os.path.abspath(__file__), out], env=env))
    import numpy as np
    import trimesh

    subprocess.check_call(["cargo", "build", "--release", "--quiet"], cwd=ROOT)
    fm = os.path.join(ROOT, "target", "release", "facemorph")
    rig = os.path.join(out, "ict.rig.json")
    subprocess.check_call([fm, "rig", "--mesh", os.path.join(SHARED, "prototype_5k.obj"), "--landmarks",
                           os.path.join(SHARED, "landmarks68.csv"), "--vertex-column", "prototype_vertex", "--out", rig],
                          stdout=subprocess.DEVNULL)
    proto = trimesh.load(os.path.join(SHARED, "prototype_5k.obj"), process=False)
    print("| target | method | face mean | face p95 | all mean | landmarks | surface | time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    methods = [("nricp_amberg", trimesh.registration.nricp_amberg)]
    if os.environ.get("PEER_METHODS") != "amberg":
        methods.append(("nricp_sumner", trimesh.registration.nricp_sumner))

    def row(k, name, res, tpath, secs):
        s = json.loads(subprocess.check_output([fm, "score", "--json", "--prototype", rig, "--morphed", res, "--target", tpath,
                                                "--correspondence", os.path.join(SHARED, "prototype_5k_correspondence.csv")]))
        print("| identity_%02d | %s | %.2f | %.2f | %.2f | %.2f | %.2f | %.1f |" % (
            k, name, s["face_mean_mm"], s["face_p95_mm"], s["all_mean_mm"], s["landmark_mean_mm"], s["surface_mean_mm"], secs))
        sys.stdout.flush()

    faster = 0
    for k in range(8):
        tpath = os.path.join(SHARED, "targets", "identity_%02d.obj" % k)
        target = trimesh.load(tpath, process=False)
        times = {}
        for name, fn in methods:
            start = time.time()
            # Both modify the meshes they are given: pass copies.
            verts = fn(proto.copy(), target.copy())
            times[name] = time.time() - start
            res = os.path.join(out, "identity_%02d_%s.obj" % (k, name))
            trimesh.Trimesh(np.asarray(verts), proto.faces, process=False).export(res)
            row(k, name, res, tpath, times[name])
        # Ours, with the defaults, timed as a user would (the whole command).
        fit_dir = os.path.join(out, "identity_%02d_facemorph" % k)
        start = time.time()
        subprocess.check_call([fm, "fit", "--prototype", rig, "--target", tpath, "--out", fit_dir],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times["facemorph"] = time.time() - start
        row(k, "facemorph", os.path.join(fit_dir, "morphed.obj"), tpath, times["facemorph"])
        faster += times["facemorph"] < times["nricp_amberg"]
    print("\nfacemorph fit faster than nricp_amberg on %d of 8 targets" % faster)


if __name__ == "__main__":
    main()
