"""Scores candidate orders on the fused policy's rehearsals (`rehearse-fused` lines of
`MMGRASP_SIM_REHEARSE=1 mmgrasp sim --all-cameras --protocol strict`): for each order, in how many
decisions its first candidate the arm can plan works. Usage:
    python3 scripts/fused_orders.py data/rehearsals/fused-strict-seeds-2000-2099.log.gz
(docs/simulation.md, thirty-fifth session)."""
import gzip
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rehearsal_lines import holds as lifts_alone  # noqa: E402


def holds(c):
    """It lifts an object the instruction fits, keeps it and moves nothing else: the trial's test."""
    return c["on_target"] and lifts_alone(c)


def load(path):
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        return [json.loads(l.split(" ", 1)[1]) for l in f if l.startswith("rehearse-fused ")]


def first_works(d, key):
    cs = [c for c in d["candidates"] if c["attempt"] is not None]
    if 2 * d["views_not_found"] > 3 or not cs:
        return False
    return holds(min(cs, key=key))


def main():
    decisions = [d for p in sys.argv[1:] for d in load(p)]
    # Lines from builds whose policy judged the hold by the candidate's own camera carry
    # `hold` and `hold_every`; those from the shipped `--all-cameras` carry `hold` (every
    # camera's) and `hold_own`.
    every = lambda c: c["hold_every"] if "hold_every" in c else c["hold"]
    own = lambda c: c["hold_own"] if "hold_own" in c else c["hold"]
    orders = {
        "risk, then hold (the policy's)": lambda c: (c["crowds"], c["not_squared_up"], -c["hold"]),
        "risk, then its own camera's hold": lambda c: (c["crowds"], c["not_squared_up"], -own(c)),
        "risk, then every camera's hold": lambda c: (c["crowds"], c["not_squared_up"], -every(c)),
        "own camera's risk, then hold": lambda c: (bool(c["crowds_own"]), c["not_squared_up"], -c["hold"]),
        "hold alone": lambda c: -c["hold"],
        "hold x object probability": lambda c: -c["hold"] * c["object_probability"],
        "risk, then hold x object probability": lambda c: (c["crowds"], c["not_squared_up"], -c["hold"] * c["object_probability"]),
    }
    for penalty in (0.1, 0.2, 0.3, 0.5):
        orders[f"hold less {penalty} a risk"] = lambda c, l=penalty: -(c["hold"] - l * c["crowds"] - l * c["not_squared_up"])
    print(f"{len(decisions)} decisions")
    for name, key in orders.items():
        print(f"{name:40s} {sum(first_works(d, key) for d in decisions)}")
    best = sum(
        2 * d["views_not_found"] <= 3 and any(holds(c) for c in d["candidates"] if c["attempt"] is not None)
        for d in decisions
    )
    print(f"{'the best candidate of the pool':40s} {best}")


if __name__ == "__main__":
    main()
