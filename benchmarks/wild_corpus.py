"""The wild corpus: real meshes from public repositories, gathered and cached for
``benchmarks/wild.py`` (issue 27).

The manifest ``benchmarks/wild_manifest.json`` (committed) names every mesh by its source
repository, commit and path (plus the files it needs beside it: an OBJ's material library and
textures, a glTF's buffers and images) and the SHA-256 of its bytes; the files themselves are
not committed (their licences are their repositories'; some are large). A few entries are
*derived*: a corpus mesh scaled by 1e-4 or 1e4 (tiny and huge coordinates), written by this
script. Nothing in the tests depends on the corpus (CI cannot reach GitHub).

Usage::

    .venv/bin/python benchmarks/wild_corpus.py --scan MIRROR...   # (re)write the manifest from
                                                                  # bare git mirrors of the sources
    .venv/bin/python benchmarks/wild_corpus.py                    # fill the cache from the mirrors
    .venv/bin/python benchmarks/wild_corpus.py --cache DIR --mirrors DIR

The cache is ``~/.cache/crosslift-wild`` (or ``--cache``), one folder per mesh. The mirrors are
bare git directories of the source repositories (``git clone --mirror``); ``--mirrors DIR`` looks
for ``DIR/OWNER+NAME/repo`` (or ``.../repo/.git``), the layout ``git clone --mirror`` gives with
that naming. A file whose bytes do not match the manifest's hash is an error.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
MANIFEST = os.path.join(HERE, "wild_manifest.json")
DEFAULT_CACHE = os.path.expanduser("~/.cache/crosslift-wild")
DEFAULT_MIRRORS = "/work/.mirror"
MESH_EXT = (".obj", ".off", ".ply", ".stl", ".glb", ".gltf")
# files of the sources that are no meshes at all on purpose: the run must refuse them in one line
NOT_SURFACES = re.compile(r"(empty|points|wireframe|^face_in_group_name\.obj$)", re.I)
# the derived entries: (source entry, scale)
SCALED = [("common-3d-test-models/stanford-bunny.obj", 1e-4), ("libigl-tutorial-data/fandisk.off", 1e4),
          ("trimesh/featuretype.STL", 1e-4), ("libigl-tutorial-data/cow.off", 1e4)]


def _git(gitdir, *args) -> bytes:
    return subprocess.run(["git", "--git-dir", gitdir, *args], check=True, capture_output=True).stdout


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _companions(path: str, data: bytes, exists) -> list[str]:
    """Paths (in the repository) of the files a mesh names beside it: an OBJ's material library and
    its maps, a glTF's buffers and images (relative URIs only)."""
    d = os.path.dirname(path)
    out: list[str] = []
    ext = os.path.splitext(path)[1].lower()
    if ext == ".obj":
        for m in re.finditer(rb"^mtllib\s+(.+?)\s*$", data, re.M):
            mtl = os.path.normpath(os.path.join(d, m.group(1).decode("utf-8", "replace")))
            if exists(mtl):
                out.append(mtl)
                mdata = exists(mtl)
                for t in re.finditer(rb"^\s*(?:map_\w+|bump)\s+(?:-\S+\s+\S+\s+)*(\S+)\s*$", mdata, re.M):
                    tex = os.path.normpath(os.path.join(d, t.group(1).decode("utf-8", "replace")))
                    if exists(tex):
                        out.append(tex)
    elif ext == ".gltf":
        try:
            js = json.loads(data)
        except ValueError:
            return out
        for item in js.get("buffers", []) + js.get("images", []):
            uri = item.get("uri", "")
            if uri and not uri.startswith("data:"):
                p = os.path.normpath(os.path.join(d, uri))
                if exists(p):
                    out.append(p)
    return sorted(set(out))


def find_mirror(mirrors: str, repo: str) -> str:
    base = os.path.join(mirrors, repo.replace("/", "+"), "repo")
    for g in (base, os.path.join(base, ".git")):
        if os.path.isfile(os.path.join(g, "HEAD")):
            return g
    raise SystemExit(f"wild_corpus: no mirror of {repo} under {mirrors} (clone it there: git clone --mirror "
                     f"https://github.com/{repo} {base})")


def scan(gitdirs: list[str], max_bytes: int) -> list[dict]:
    """Manifest entries of every mesh file in the mirrors ``gitdirs`` (HEAD)."""
    entries = []
    seen: set[str] = set()
    for g in gitdirs:
        url = _git(g, "config", "--get", "remote.origin.url").decode().strip() if _has_remote(g) else ""
        repo = _repo_name(g, url)
        commit = _git(g, "rev-parse", "HEAD").decode().strip()
        listing = _git(g, "ls-tree", "-r", "-l", "HEAD").decode().splitlines()
        sizes = {}
        for line in listing:
            meta, path = line.split("\t", 1)
            sz = meta.split()[3]
            sizes[path] = int(sz) if sz.isdigit() else -1
        cache: dict[str, bytes | None] = {}

        def exists(p, g=g, sizes=sizes, cache=cache):
            if sizes.get(p, -1) < 0:
                return None
            if p not in cache:
                try:
                    cache[p] = _git(g, "show", f"HEAD:{p}")
                except subprocess.CalledProcessError:  # a blob the snapshot lacks
                    cache[p] = None
            return cache[p]

        for path, size in sorted(sizes.items()):
            if not path.lower().endswith(MESH_EXT) or size < 0 or size > max_bytes:
                continue
            data = exists(path)
            if data is None:
                continue
            h = _sha(data)
            if h in seen:  # the same bytes under another name or in another repository
                continue
            seen.add(h)
            stem = path.replace("/", "_")  # with the extension: bunny.off and bunny.obj both
            for pre in ("models_", "data_"):
                stem = stem[len(pre):] if stem.startswith(pre) else stem
            name = f"{repo.split('/')[1]}/{stem}"
            entries.append(dict(name=name, repo=repo, commit=commit, path=path, sha256=h, bytes=len(data),
                                companions=[dict(path=c, sha256=_sha(exists(c))) for c in
                                            _companions(path, data, exists)],
                                expect="refusal" if NOT_SURFACES.search(os.path.basename(path)) else "surface"))
    names = {e["name"] for e in entries}
    for src, s in SCALED:
        if src in names:
            entries.append(dict(name=f"{src}@x{s:g}", derived_from=src, scale=s, expect="surface"))
    return entries


def _has_remote(g):
    return subprocess.run(["git", "--git-dir", g, "config", "--get", "remote.origin.url"],
                          capture_output=True).returncode == 0


def _repo_name(gitdir, url):
    m = re.search(r"github\.com[/:]([^/]+/[^/.]+)", url)
    if m:
        return m.group(1)
    # the mirror layout OWNER+NAME/repo
    parts = os.path.normpath(gitdir).split(os.sep)
    for p in reversed(parts):
        if "+" in p:
            return p.replace("+", "/", 1)
    raise SystemExit(f"wild_corpus: cannot tell the repository of {gitdir}")


def mesh_file(cache: str, entry: dict) -> str:
    """Path of the entry's mesh file in the cache."""
    if "derived_from" in entry:
        return os.path.join(cache, entry["name"].replace("/", "__"), "mesh.ply")
    return os.path.join(cache, entry["name"].replace("/", "__"), entry["path"])


def fill(entries: list[dict], cache: str, mirrors: str) -> int:
    """Write every entry's files into the cache (checked against the hashes); returns how many
    were written."""
    by_name = {e["name"]: e for e in entries}
    n = 0
    for e in entries:
        target = mesh_file(cache, e)
        if os.path.exists(target):
            continue
        os.makedirs(os.path.dirname(target), exist_ok=True)
        if "derived_from" in e:
            _write_scaled(mesh_file(cache, by_name[e["derived_from"]]), e["scale"], target)
        else:
            g = find_mirror(mirrors, e["repo"])
            root = os.path.join(cache, e["name"].replace("/", "__"))
            for path, h in [(e["path"], e["sha256"])] + [(c["path"], c["sha256"]) for c in e["companions"]]:
                data = _git(g, "show", f"{e['commit']}:{path}")
                if _sha(data) != h:
                    raise SystemExit(f"wild_corpus: {e['repo']}:{path} does not match the manifest's hash")
                out = os.path.join(root, path)
                os.makedirs(os.path.dirname(out), exist_ok=True)
                with open(out + ".part", "wb") as fh:
                    fh.write(data)
                os.replace(out + ".part", out)
        n += 1
    return n


def _write_scaled(src: str, scale: float, target: str) -> None:
    import trimesh

    from crosslift.mesh.load import load_mesh

    m = load_mesh(src)
    trimesh.Trimesh(np.asarray(m.V) * scale, np.asarray(m.F), process=False).export(target + ".part.ply")
    os.replace(target + ".part.ply", target)


def load_manifest(path: str = MANIFEST) -> list[dict]:
    with open(path) as fh:
        return json.load(fh)["meshes"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scan", nargs="+", metavar="GITDIR", help="rewrite the manifest from these bare mirrors")
    ap.add_argument("--extra", nargs="*", default=[], metavar="GITDIR",
                    help="with --scan: more mirrors, scanned after the others")
    ap.add_argument("--max-bytes", type=int, default=30_000_000, help="with --scan: skip larger files")
    ap.add_argument("--cache", default=DEFAULT_CACHE)
    ap.add_argument("--mirrors", default=DEFAULT_MIRRORS)
    ap.add_argument("--manifest", default=MANIFEST)
    a = ap.parse_args(argv)
    if a.scan:
        entries = scan(a.scan + a.extra, a.max_bytes)
        with open(a.manifest + ".part", "w") as fh:
            json.dump(dict(about="benchmarks/wild_corpus.py: the wild corpus, by repository, commit and path",
                           meshes=entries), fh, indent=1)
            fh.write("\n")
        os.replace(a.manifest + ".part", a.manifest)
        print(f"{len(entries)} meshes in {a.manifest}")
        return 0
    entries = load_manifest(a.manifest)
    n = fill(entries, a.cache, a.mirrors)
    print(f"{len(entries)} meshes in {a.cache} ({n} written now)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
