#!/usr/bin/env python3
"""The ablation table from the runs kept in a RESULTS folder of scripts/ablations.sh.

    python3 scripts/ablation-table.py docs/ablations

One Markdown row per variant: the seeds run, each split's AP (mean over seeds), the overall AP per
seed and its mean with a 95 % interval. The interval is a bootstrap over the test scenes (10 000
draws, seed 0 for each variant): each draw resamples the scenes and averages their AP over every seed of the
variant, so it holds both the scenes' spread and the seeds'. Standard library only.
"""
import json
import pathlib
import random
import re
import sys

DRAWS = 10_000
SPLITS = ("seen", "similar", "novel")


def main(folder: str) -> None:
    runs: dict[str, dict[int, dict]] = {}
    for path in sorted(pathlib.Path(folder).glob("*-s*.json")):
        m = re.fullmatch(r"(.+)-s(\d+)", path.stem)
        if m:
            runs.setdefault(m.group(1), {})[int(m.group(2))] = json.loads(path.read_text())
    print("| variant | seeds | Seen AP | Similar AP | Novel AP | all AP (per seed) | all mean (95 % interval) |")
    print("|---|---|---|---|---|---|---|")
    for variant, by_seed in runs.items():
        # Seeded per variant, so one variant's interval does not move when another is added.
        rng = random.Random(0)
        seeds = sorted(by_seed)
        mean = lambda xs: sum(xs) / len(xs)
        split = {s: mean([by_seed[k]["splits"][s]["ap"] for k in seeds]) for s in SPLITS}
        per_seed = [by_seed[k]["splits"]["all"]["ap"] for k in seeds]
        # Scene AP averaged over the seeds, per test scene (every run has the same scenes).
        scenes = [
            mean([by_seed[k]["scenes"][i]["ap"] for k in seeds])
            for i in range(len(by_seed[seeds[0]]["scenes"]))
        ]
        draws = sorted(mean([rng.choice(scenes) for _ in scenes]) for _ in range(DRAWS))
        lo, hi = draws[int(0.025 * DRAWS)], draws[int(0.975 * DRAWS) - 1]
        print(
            f"| {variant} | {','.join(map(str, seeds))} | {split['seen']:.2f} | {split['similar']:.2f} "
            f"| {split['novel']:.2f} | {' / '.join(f'{a:.2f}' for a in per_seed)} "
            f"| **{mean(per_seed):.2f}** ({lo:.1f}-{hi:.1f}) |"
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/ablations")
