#!/usr/bin/env python3
"""Installs one package of web/package-lock.json into web/node_modules straight from the npm registry,
without npm: the tarball the lock pins, checked against the lock's integrity hash before anything is
written. CI machines come with a Node.js whose npm may be missing, and Debian's npm package conflicts
with such a Node.js; three.js is a plain file, so nothing of npm's is needed to install it.

usage: fetch_npm_package.py WEB_DIR PACKAGE   (registry: $npm_config_registry or registry.npmjs.org)
"""
import base64
import hashlib
import io
import json
import os
import pathlib
import shutil
import sys
import tarfile
import urllib.request


def main() -> None:
    web, name = pathlib.Path(sys.argv[1]), sys.argv[2]
    lock = json.loads((web / "package-lock.json").read_text())
    entry = lock["packages"].get(f"node_modules/{name}")
    if entry is None:
        sys.exit(f"setup: {name} is not in {web / 'package-lock.json'}")
    version, integrity = entry["version"], entry["integrity"]
    algorithm, expected = integrity.split("-", 1)
    registry = os.environ.get("npm_config_registry", "https://registry.npmjs.org").rstrip("/")
    url = f"{registry}/{name}/-/{name.split('/')[-1]}-{version}.tgz"
    with urllib.request.urlopen(url, timeout=300) as response:
        data = response.read()
    got = base64.b64encode(hashlib.new(algorithm, data).digest()).decode()
    if got != expected:
        sys.exit(f"setup: {url} does not match the {algorithm} integrity in package-lock.json "
                 f"(got {got[:16]}..., want {expected[:16]}...): nothing installed")
    dest = web / "node_modules" / name
    partial = dest.with_name(dest.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        for member in tar.getmembers():
            # npm tarballs hold everything under package/; anything else, or a path that climbs out, is refused.
            parts = pathlib.PurePosixPath(member.name).parts
            if not parts or parts[0] != "package" or ".." in parts or member.name.startswith("/"):
                sys.exit(f"setup: {url} holds an unexpected path {member.name!r}: nothing installed")
            if not member.isfile():
                continue
            out = partial.joinpath(*parts[1:])
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(tar.extractfile(member).read())
    shutil.rmtree(dest, ignore_errors=True)
    partial.rename(dest)
    print(f"setup: {name} {version} from {registry} into {dest} ({len(data)} bytes, {algorithm} checked)")


if __name__ == "__main__":
    main()
