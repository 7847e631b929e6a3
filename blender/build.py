"""Build the CrossLift Blender extension: ``python blender/build.py [--out dist]``.

Assembles ``build/blender/crosslift/`` from the add-on (``blender/crosslift_blender``), a copy of
the ``crosslift`` package (``src/crosslift``), the manifest (``blender_manifest.toml`` with the
version, platforms and wheel list filled in) and the wheels of ``blender/requirements.txt``
(downloaded once per platform into ``wheels/PLATFORM/`` with ``pip download --only-binary``),
then zips it with Blender's own ``blender_ext.py build`` and checks the zip with
``blender_ext.py validate``. ``blender_ext.py`` comes with Blender and with the ``bpy`` wheel
(``bpy/VERSION/scripts/addons_core/bl_pkg/cli/blender_ext.py``); it is looked for in
``--blender-ext``, ``$BLENDER_EXT``, ``.venv-bpy`` and beside a ``blender`` on the PATH. Without
it the zip is written with Python's zipfile (and not validated; the build says so).

Blender brings its own numpy (1.26 in 4.2 to 4.5), so numpy is not bundled, and the wheels are
resolved with numpy pinned to that version: only versions that declare numpy 1.x support are
taken. Packages Blender's Python already ships (requests and its dependencies) are left out too.
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import os
import re
import shutil
import subprocess
import sys
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ADDON = os.path.join(ROOT, "blender", "crosslift_blender")
REQUIREMENTS = os.path.join(ROOT, "blender", "requirements.txt")
BLENDER_NUMPY = "1.26.4"
PYTHON_VERSION = "3.11"
# already in Blender's Python: bundling them again would shadow Blender's own copies
SKIP = {"numpy", "requests", "urllib3", "certifi", "idna", "charset_normalizer", "zstandard", "cython"}
# pip --platform tags per Blender platform name
PLATFORMS = {
    "linux-x64": ["manylinux2014_x86_64", "manylinux_2_17_x86_64", "manylinux_2_28_x86_64",
                  "manylinux1_x86_64", "manylinux_2_5_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_13_0_arm64", "macosx_14_0_arm64",
                    "macosx_10_9_universal2", "macosx_10_13_universal2"],
}


class BuildError(Exception):
    pass


# the licences a bundled wheel may declare: the extension platform takes GPL-compatible ones, and
# the project's own core is permissive, so no GPL wheel is bundled (LGPL and the GCC runtime
# exception of scipy's bundled libgfortran are not declared in these fields)
GPL = re.compile(r"(?<!L)GPL|GNU General Public License|GNU Affero")


def wheel_licences(path: str) -> list[str]:
    """The licence fields of a wheel's METADATA (License-Expression, the first line of License,
    the License classifiers)."""
    with zipfile.ZipFile(path) as z:
        meta = next((n for n in z.namelist() if n.endswith(".dist-info/METADATA")), None)
        text = z.read(meta).decode("utf-8", "replace") if meta else ""
    out = []
    for line in text.split("\n\n", 1)[0].splitlines():
        if line.startswith(("License-Expression:", "License:", "Classifier: License ::")):
            out.append(line.split(":", 1)[1].strip())
    return out


def check_licences(wheels: list[str]) -> None:
    """Refuse a GPL wheel.

    Raises
    ------
    BuildError
        A wheel whose metadata declares a GPL licence.
    """
    for w in wheels:
        bad = [x for x in wheel_licences(w) if GPL.search(x)]
        if bad:
            raise BuildError(f"{os.path.basename(w)} is GPL licensed ({bad[0][:80]}); leave it out of "
                             "blender/requirements.txt")


def version() -> str:
    """The package version: ``__version__`` of ``src/crosslift/__init__.py``, its one source."""
    with open(os.path.join(ROOT, "src", "crosslift", "__init__.py")) as fh:
        m = re.search(r'^__version__\s*=\s*"([^"]+)"', fh.read(), re.M)
    return m.group(1) if m else "0.0.0"


def requirements() -> list[str]:
    with open(REQUIREMENTS) as fh:
        return [ln.split("#")[0].strip() for ln in fh if ln.split("#")[0].strip()]


def download_wheels(platform: str, cache: str) -> list[str]:
    """The wheels of ``requirements.txt`` for ``platform`` (downloaded unless cached)."""
    reqs = requirements()
    folder = os.path.join(cache, platform)
    stamp = os.path.join(folder, ".requirements")
    key = hashlib.sha256("\n".join(reqs + [BLENDER_NUMPY, PYTHON_VERSION]).encode()).hexdigest()
    if not (os.path.isfile(stamp) and open(stamp).read() == key):
        shutil.rmtree(folder, ignore_errors=True)
        os.makedirs(folder)
        constraints = os.path.join(folder, ".constraints.txt")
        with open(constraints, "w") as fh:
            fh.write(f"numpy=={BLENDER_NUMPY}\n")
        cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--only-binary", ":all:", "--dest", folder,
               "--python-version", PYTHON_VERSION, "--implementation", "cp", "-c", constraints]
        for tag in PLATFORMS[platform]:
            cmd += ["--platform", tag]
        env = dict(os.environ, PIP_DISABLE_PIP_VERSION_CHECK="1")
        print(f"[build] downloading wheels for {platform} ...", flush=True)
        r = subprocess.run(cmd + reqs, env=env, capture_output=True, text=True)
        if r.returncode != 0:
            lines = [ln for ln in (r.stderr or r.stdout).splitlines() if ln.startswith("ERROR")]
            raise BuildError(f"no wheels for {platform}: {lines[0] if lines else r.stderr.strip()[-300:]}")
        with open(stamp, "w") as fh:
            fh.write(key)
    wheels = []
    for w in sorted(glob.glob(os.path.join(folder, "*.whl"))):
        name = os.path.basename(w).split("-")[0].lower().replace("-", "_")
        if name not in SKIP:
            wheels.append(w)
    return wheels


def manifest(platforms: list[str], wheels: list[str]) -> str:
    with open(os.path.join(ADDON, "blender_manifest.toml")) as fh:
        text = fh.read()
    text = text.replace('version = "0.0.0"', f'version = "{version()}"', 1)
    extra = "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]\n"
    extra += "wheels = [\n" + "".join(f'  "./wheels/{os.path.basename(w)}",\n' for w in wheels) + "]\n"
    # top-level keys go before the first [table]
    head, sep, tail = text.partition("\n[")
    return head.rstrip("\n") + "\n" + extra + (("\n[" + tail) if sep else "")


def assemble(stage: str, platforms: list[str], wheels: list[str]) -> None:
    shutil.rmtree(stage, ignore_errors=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "blender_manifest.toml")
    shutil.copytree(ADDON, stage, ignore=ignore)
    shutil.copytree(os.path.join(ROOT, "src", "crosslift"), os.path.join(stage, "crosslift"),
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy2(os.path.join(ROOT, "blender", "THIRD_PARTY.md"), stage)  # the bundled wheels' licences
    os.makedirs(os.path.join(stage, "wheels"))
    for w in wheels:
        shutil.copy2(w, os.path.join(stage, "wheels"))
    with open(os.path.join(stage, "blender_manifest.toml"), "w") as fh:
        fh.write(manifest(platforms, wheels))


def find_blender_ext(explicit: str | None) -> str | None:
    cands = [explicit, os.environ.get("BLENDER_EXT")]
    cands += sorted(glob.glob(os.path.join(ROOT, ".venv-bpy", "lib", "python3*", "site-packages", "bpy", "*",
                                           "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py")))
    exe = shutil.which("blender")
    if exe:
        cands += sorted(glob.glob(os.path.join(os.path.dirname(os.path.realpath(exe)), "*", "scripts",
                                               "addons_core", "bl_pkg", "cli", "blender_ext.py")))
    return next((c for c in cands if c and os.path.isfile(c)), None)


def run_blender_ext(tool: str, *args) -> str:
    r = subprocess.run([sys.executable, tool, *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"blender_ext.py {args[0]} failed: {(r.stdout + r.stderr).strip()[-500:]}")
    return r.stdout


def zip_folder(stage: str, path: str) -> None:
    with zipfile.ZipFile(path + ".tmp", "w", zipfile.ZIP_DEFLATED) as z:
        for dirpath, _, files in os.walk(stage):
            for f in sorted(files):
                full = os.path.join(dirpath, f)
                z.write(full, os.path.relpath(full, stage))
    os.replace(path + ".tmp", path)


def build(out: str, platforms: list[str], cache: str, blender_ext: str | None = None) -> list[str]:
    """Build the extension zip(s) into ``out``; returns their paths."""
    for p in platforms:
        if p not in PLATFORMS:
            raise BuildError(f"unknown platform '{p}'; use some of {', '.join(PLATFORMS)}")
    wheels, kept = [], []
    for p in platforms:
        try:
            wheels += download_wheels(p, cache)
            kept.append(p)
        except BuildError as exc:
            if len(platforms) == 1:
                raise
            print(f"[build] warning: {exc}; leaving {p} out", file=sys.stderr)
    # pure-Python wheels come once per platform: keep one of each file name
    wheels = list({os.path.basename(w): w for w in wheels}.values())
    check_licences(wheels)
    stage = os.path.join(ROOT, "build", "blender", "crosslift")
    assemble(stage, kept, wheels)
    os.makedirs(out, exist_ok=True)
    tool = find_blender_ext(blender_ext)
    before = set(glob.glob(os.path.join(out, "crosslift-*.zip")))
    for old in before:
        os.unlink(old)
    if tool:
        args = ["build", "--source-dir", stage, "--output-dir", out]
        if len(kept) > 1:
            args.append("--split-platforms")
        run_blender_ext(tool, *args)
        zips = sorted(glob.glob(os.path.join(out, "crosslift-*.zip")))
        for z in zips:
            run_blender_ext(tool, "validate", z)
        print(f"[build] validated with {tool}")
    else:
        zips = [os.path.join(out, f"crosslift-{version()}.zip")]
        zip_folder(stage, zips[0])
        print("[build] warning: blender_ext.py not found (install the bpy wheel into .venv-bpy or pass "
              "--blender-ext); the zip was written with zipfile and not validated", file=sys.stderr)
    for z in zips:
        print(f"[build] {z} ({os.path.getsize(z) / 2**20:.1f} MiB)")
    return zips


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=os.path.join(ROOT, "dist"), help="output folder (default dist/)")
    p.add_argument("--platforms", default="linux-x64",
                   help=f"comma-separated Blender platforms ({', '.join(PLATFORMS)}; default linux-x64)")
    p.add_argument("--wheels", default=os.path.join(ROOT, "wheels"), help="wheel cache folder (default wheels/)")
    p.add_argument("--blender-ext", default=None, help="path of Blender's blender_ext.py")
    args = p.parse_args(argv)
    try:
        build(args.out, [s.strip() for s in args.platforms.split(",") if s.strip()], args.wheels, args.blender_ext)
    except BuildError as exc:
        print(f"build: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
