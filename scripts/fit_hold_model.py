#!/usr/bin/env python3
"""Fits the hold model (crates/semantic/src/hold.rs) to the simulation's rehearsals.

Each rehearsal line (`MMGRASP_SIM_REHEARSE=1 mmgrasp sim --policy mmgrasp --protocol strict ...`,
stderr) lists every candidate of a decision with its grip measures (`grip`, the order of
`mmgrasp_geometry::grip::GripFeatures::NAMES`) and how it ended when tried in a copy of the world.
A candidate holds when it lifts the object it aims at, keeps it, and moves nothing it reaches
2 cm or more. The model is an L2-regularised logistic regression on the standardised measures.

Besides the constants for hold.rs it prints, per block of seeds left out, how many first
candidates would work if each decision's likely boxes' candidates were offered by the model's
probability (fit on the other blocks), against the order the run used: the strict protocol's
success in one action, read from the rehearsals (the rehearsal of the first candidate the arm can
plan is that trial's attempt).

    python3 scripts/fit_hold_model.py RUN/reh-1000.log RUN/reh-1100.log ...
    python3 scripts/fit_hold_model.py data/rehearsals/strict-seeds-1*.log.gz   # the shipped fit

(a log may be gzipped; data/rehearsals holds the rehearsal lines of seeds 1000-1499 that FITTED
was fitted to).

Needs numpy only.
"""
import gzip
import json
import os
import sys
from collections import namedtuple

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rehearsal_lines import holds  # noqa: E402

# One candidate: its grip measures, whether it held, whether the arm could plan it, whether it
# aims at a correct object, whether it lies on a likely box, its rank as run, its decision, and its
# execution risks (crowds a neighbour, not squared up).
Row = namedtuple("Row", "grip holds planned on_target likely rank decision risk")

L2_CHOICES = (1.0, 10.0, 100.0, 1000.0)
LIKELY_BOX_FRACTION = 0.1  # crate::ranking::LIKELY_BOX_FRACTION


def decisions(path):
    with (gzip.open(path, "rt") if path.endswith(".gz") else open(path)) as lines:
        yield from (json.loads(line[len("rehearse "):]) for line in lines if line.startswith("rehearse "))


def rows_of(paths):
    """A `Row` per candidate with grip measures."""
    out, d = [], 0
    for path in paths:
        for r in decisions(path):
            p = r["boxes"] or []
            top = max(p) if p else 0.0
            for c in r["candidates"]:
                if c.get("grip") is None:
                    continue
                likely = c["object"] is not None and p[c["object"]] >= LIKELY_BOX_FRACTION * top
                risk = (bool(c["crowds_a_neighbour"]), bool(c["not_squared_up"]))
                out.append(Row(c["grip"], holds(c), c["attempt"] is not None, c["on_target"], likely, c["rank"], d, risk))
            d += 1
    return out


def fit(rows, l2):
    planned = [r for r in rows if r.planned]
    x = np.array([r.grip for r in planned], float)
    y = np.array([r.holds for r in planned], float)
    mean, scale = x.mean(0), x.std(0)
    scale[scale < 1e-9] = 1.0
    z = np.c_[(x - mean) / scale, np.ones(len(x))]
    w = np.zeros(z.shape[1])
    penalty = l2 * np.diag(np.r_[np.ones(len(w) - 1), 0.0])
    for _ in range(100):
        p = 1.0 / (1.0 + np.exp(-z @ w))
        g = z.T @ (p - y) + penalty @ w
        h = (z * (p * (1 - p))[:, None]).T @ z + penalty
        step = np.linalg.solve(h, g)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return mean, scale, w[:-1], w[-1]


def logit(model, f):
    mean, scale, w, b = model
    return float(((np.asarray(f) - mean) / scale) @ w + b)


def first_that_works(rows, model):
    """Decisions whose first plannable candidate holds on a correct object: (as run, by the model)."""
    by = {}
    for r in rows:
        by.setdefault(r.decision, []).append(r)

    def works(order):
        first = next((r for r in order if r.planned), None)
        return first is not None and first.holds and first.on_target

    run = ordered = 0
    for cs in by.values():
        cs.sort(key=lambda r: r.rank)
        pool = [r for r in cs if r.likely]
        rest = [r for r in cs if not r.likely]
        # crate::ranking::likely_boxes_by_score: the execution risks first, then the model.
        pool_by_model = sorted(pool, key=lambda r: (r.risk, -logit(model, r.grip)))
        run += works(cs)
        ordered += works(pool_by_model + rest)
    return run, ordered, len(by)


def main(paths):
    blocks = [rows_of([p]) for p in paths]
    best = None
    for l2 in L2_CHOICES:
        print(f"L2 {l2:g}: left out         as run  by the model  decisions")
        total = [0, 0, 0]
        for k, path in enumerate(paths):
            train = [r for j, b in enumerate(blocks) if j != k for r in b]
            run, ordered, n = first_that_works(blocks[k], fit(train, l2))
            total = [total[0] + run, total[1] + ordered, total[2] + n]
            print(f"  {path[-24:]:24s} {run:6d}  {ordered:12d}  {n:9d}")
        print(f"  {'all':24s} {total[0]:6d}  {total[1]:12d}  {total[2]:9d}")
        if best is None or total[1] > best[1]:
            best = (l2, total[1])
    print(f"fitted on every block with L2 {best[0]:g} (the most first candidates that work left out)")
    mean, scale, w, b = fit([r for b in blocks for r in b], best[0])
    fmt = lambda v: ", ".join(f"{x:.6e}" for x in v)
    print(f"mean: [{fmt(mean)}],\nscale: [{fmt(scale)}],\nweights: [{fmt(w)}],\nbias: {b:.6e},")


if __name__ == "__main__":
    main(sys.argv[1:])
