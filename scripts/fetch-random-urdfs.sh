#!/usr/bin/env bash
# Fetches the 1000 procedural meshes of pybullet_data/random_urdfs (zlib licence) from the pybullet
# wheel on PyPI into assets/random_urdfs (git-ignored; never committed). Use them as extra Unknown
# objects:  mmgrasp data generate --out DIR --extra-unknown assets/random_urdfs
set -euo pipefail
cd "$(dirname "$0")/.."
dest=assets/random_urdfs
if [ -d "$dest" ] && [ -n "$(ls -A "$dest" 2>/dev/null)" ]; then
  echo "$dest already present"; exit 0
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download --quiet --no-deps "pybullet==3.2.7" -d "$tmp"
mkdir -p "$dest"
python3 - "$tmp" "$dest" <<'PY'
import pathlib, sys, zipfile
src, dest = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
wheel = next(src.glob("pybullet-*.whl"))
n = 0
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        p = pathlib.PurePosixPath(name)
        if len(p.parts) == 4 and p.parts[1] == "random_urdfs" and p.suffix == ".obj" and not p.stem.endswith("_coll"):
            (dest / p.name).write_bytes(z.read(name))
            n += 1
print(f"{n} meshes in {dest}")
PY
