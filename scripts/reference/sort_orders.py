#!/usr/bin/env python3
"""Golden tie orders for crates/geometry/src/reference_sort.rs, from the real sorts.

    V/bin/python scripts/reference/sort_orders.py > crates/geometry/tests/fixtures/sort_orders.json

V: the reference venv (numpy 1.23.5, as graspnetAPI 1.2.11 uses). `grasp_nms` orders grasps with
libstdc++'s std::sort of (index, score) pairs by `score >`; the script compiles that call with g++
and runs it on the same vectors. Vectors: lengths 0-40 and a few hundred, scores drawn from a few
values (many ties), from many (few), and sorted runs (the depth-limit and heapsort paths).
"""
import json
import os
import subprocess
import tempfile

import numpy as np

CPP = r"""
#include <algorithm>
#include <cstdio>
#include <vector>
struct arg_value { unsigned int arg; double score; };
bool gt(arg_value a, arg_value b) { return a.score > b.score; }
int main() {
  int n;
  while (std::scanf("%d", &n) == 1) {
    std::vector<arg_value> v(n);
    for (int i = 0; i < n; i++) { v[i].arg = i; std::scanf("%lf", &v[i].score); }
    std::sort(v.begin(), v.end(), gt);
    for (int i = 0; i < n; i++) std::printf("%u ", v[i].arg);
    std::printf("\n");
  }
}
"""


def vectors(rng):
    out = []
    for n in list(range(0, 41)) + [63, 64, 65, 100, 257, 600]:
        for distinct in (1, 2, 3, 7, 1000):
            out.append(rng.integers(0, distinct, size=n) / 7.0)
        out.append(np.sort(rng.integers(0, 5, size=n) / 5.0))
        out.append(np.sort(rng.integers(0, 5, size=n) / 5.0)[::-1].copy())
    # Organ pipe and sawtooth shapes drive the median-of-three to bad pivots (heapsort paths).
    for n in (100, 300, 1000):
        half = np.arange(n // 2) / n
        out.append(np.concatenate([half, half[::-1]]))
        out.append((np.arange(n) % 9) / 9.0)
    return out


def main():
    rng = np.random.default_rng(0)
    vs = vectors(rng)
    with tempfile.TemporaryDirectory() as d:
        src, exe = os.path.join(d, "s.cpp"), os.path.join(d, "s")
        open(src, "w").write(CPP)
        subprocess.run(["g++", "-O2", "-o", exe, src], check=True)
        text = "".join("%d %s\n" % (len(v), " ".join(repr(float(x)) for x in v)) for v in vs)
        lines = subprocess.run([exe], input=text, capture_output=True, text=True, check=True).stdout.splitlines()
    cases = []
    for v, line in zip(vs, lines):
        cases.append({
            "keys": [float(x) for x in v],
            "numpy_argsort": [int(i) for i in np.argsort(v)],
            "numpy_argsort_of_negated": [int(i) for i in np.argsort(-v)],
            "grasp_nms_order": [int(i) for i in line.split()],
        })
    print(json.dumps({"numpy": np.__version__, "cases": cases}))


if __name__ == "__main__":
    main()
