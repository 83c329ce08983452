#!/usr/bin/env python3
"""Compare held-out runs: the face error (ICT's face part, mean, mm) of each case under
several labels of `benches/heldout.py`, over one or more sets, beside the peer's
(`nricp_amberg`), with the median, mean and worst over all the cases and how many
cases the peer wins. Reads the JSON that heldout.py wrote; fits nothing.

    python3 benches/heldout_compare.py --sets tune,tune2,tune3 LABEL [LABEL ...]

The peer's figures come from the first run of a set that has them (heldout.py without
--no-peer). A `*` marks a case the peer fits better.
"""
import argparse
import glob
import json
import os
import statistics

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def peer_faces(base):
    """The peer's face error per case, from any run of this set that ran the peer."""
    for path in sorted(glob.glob(os.path.join(base, "*.json"))):
        rows = json.load(open(path)).get("rows", [])
        if rows and any("peer" in r or "peer_error" in r for r in rows):
            return {r["case"]: r.get("peer", {}).get("face") for r in rows}
    return {}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("labels", nargs="+")
    ap.add_argument("--sets", default="tune,tune2,tune3")
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "heldout"))
    a = ap.parse_args()
    totals = {label: [] for label in a.labels}
    print("| set | case | peer | " + " | ".join(a.labels) + " |")
    print("|---|---|---|" + "---|" * len(a.labels))
    for s in a.sets.split(","):
        base = os.path.join(a.out, s)
        peer = peer_faces(base)
        runs = {}
        for label in a.labels:
            path = os.path.join(base, label + ".json")
            rows = json.load(open(path))["rows"] if os.path.exists(path) else []
            runs[label] = {r["case"]: r for r in rows}
        cases = list(peer) or list(next(iter(runs.values())))
        for case in cases:
            p = peer.get(case)
            cells = []
            for label in a.labels:
                r = runs[label].get(case)
                if r is None or "ours" not in r:
                    cells.append("fails" if r else "-")
                    continue
                v = r["ours"]["face"]
                totals[label].append((v, p))
                cells.append("%.3f%s" % (v, "*" if p is not None and v > p else ""))
            print("| %s | %s | %s | %s |" % (s, case, "%.3f" % p if p is not None else "fails", " | ".join(cells)))
    print()
    print("| label | cases | median | mean | worst | peer better |")
    print("|---|---|---|---|---|---|")
    for label, vals in totals.items():
        if not vals:
            continue
        faces = [v for v, _ in vals]
        lost = sum(1 for v, p in vals if p is not None and v > p)
        print("| %s | %d | %.3f | %.3f | %.3f | %d |" % (
            label, len(vals), statistics.median(faces), statistics.mean(faces), max(faces), lost))


if __name__ == "__main__":
    main()
