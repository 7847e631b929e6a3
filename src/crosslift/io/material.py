"""The material library (MTL) of an OBJ and the images it names: what is read, and what is
carried beside an OBJ output.

A mesh file names other files by any path (``mtllib /etc/passwd``, ``bump ../../key.png``,
``refl ~/.gitconfig``); a run reads or copies only these:

* the material library inside the OBJ's own folder, a regular file of at most 4 MB;
* an image inside the material library's own folder, a regular file that decodes as an image
  of at most :data:`crosslift.io.images.MAX_PIXELS` pixels.

Both are checked on the resolved path (links included), and no part of the path inside the
folder may be hidden (start with a dot). Anything else is skipped and said in one line
(:func:`skipped_line`).

The material library beside an OBJ output is written by us, not copied: the material
statements whose values are numbers, the material names, and the image statements of the
images kept. Those images are copied beside it byte for byte, never more readable than their
source (:func:`crosslift.io.atomic.file_perms`), and never over another file.
"""

from __future__ import annotations

import os
import re
import shutil

from crosslift.errors import ImageError, InputError
from crosslift.io.atomic import atomic_write, file_perms
from crosslift.io.images import read_image
from crosslift.io.paths import open_regular, read_regular

__all__ = ["asset_file", "image_file", "material_library", "material_texture", "copy_material_library", "skipped_line",
           "MAP_STATEMENTS"]

# material-file statements that name an image (the file name is their last token)
MAP_STATEMENTS = ("map_", "bump", "disp", "decal", "refl", "norm")
# statements kept when every value is a number
_NUMERIC = {"ka", "kd", "ks", "ke", "tf", "ns", "ni", "d", "tr", "illum", "sharpness", "pr", "pm", "ps", "pc",
            "pcr", "aniso", "anisor"}
# an image statement's options (-s 1 1 1, -clamp on, -imfchan r): short words and numbers
_OPTION = re.compile(r"^[-+\w.]{1,32}$")
_NAME = re.compile(r"^[^\x00-\x1f]{1,256}$")
# a material library is a few kilobytes; a larger file is not one and is not read
MAX_BYTES = 4 << 20


def asset_file(name: str, folder: str) -> tuple[str | None, str]:
    """Resolve the file ``name`` that an asset in ``folder`` names.

    Returns
    -------
    (path, why)
        The resolved path and "" when it is a regular file inside ``folder`` (through any link)
        with no hidden part there; else None and why not ("outside its folder", "hidden",
        "missing", "not a file").
    """
    if "\x00" in name:
        return None, "not a file"
    root = os.path.realpath(folder)
    real = os.path.realpath(os.path.join(folder, name))
    if real == root:
        return None, "not a file"
    if not real.startswith(root.rstrip(os.sep) + os.sep):
        return None, "outside its folder"
    if any(p.startswith(".") for p in os.path.relpath(real, root).split(os.sep)):
        return None, "hidden"
    if not os.path.exists(real):
        return None, "missing"
    if not os.path.isfile(real):
        return None, "not a file"
    return real, ""


def _is_image(path: str) -> bool:
    try:
        read_image(path, "texture image", over_white=False)
    except ImageError:
        return False
    return True


def image_file(name: str, folder: str) -> tuple[str | None, str]:
    """:func:`asset_file`, for an image: also None, "not an image" when it does not decode."""
    path, why = asset_file(name, folder)
    if path is not None and not _is_image(path):
        return None, "not an image"
    return path, why


def material_library(obj_path, mtllib: str) -> tuple[str | None, str]:
    """The material library ``mtllib`` of the OBJ ``obj_path`` (:func:`asset_file` in its folder);
    None, "larger than 4 MB" for a file over :data:`MAX_BYTES`."""
    path, why = asset_file(mtllib, os.path.dirname(os.path.abspath(os.fspath(obj_path))))
    if path is not None and os.path.getsize(path) > MAX_BYTES:
        return None, f"larger than {MAX_BYTES >> 20} MB"
    return path, why


def _lines(mtl: str) -> list[str]:
    """The lines of the material library ``mtl``: a regular file of at most :data:`MAX_BYTES`."""
    data = read_regular(mtl, "material file", InputError, limit=MAX_BYTES)
    return data.decode("utf-8-sig", errors="replace").splitlines()


def _image_statement(parts) -> bool:
    return len(parts) > 1 and parts[0].lower().startswith(MAP_STATEMENTS)


def material_texture(mtl) -> tuple[str | None, str, str]:
    """The file of the first ``map_Kd`` of the material library ``mtl``: ``(path, name, why)``
    as :func:`asset_file` gives them, with the name written there; (None, "", "") when there is
    no ``map_Kd``. The caller decodes it."""
    folder = os.path.dirname(os.path.abspath(mtl))
    for line in _lines(mtl):
        parts = line.split()
        if len(parts) > 1 and parts[0] == "map_Kd":
            path, why = asset_file(parts[-1], folder)
            return path, parts[-1], why
    return None, "", ""


def _image_beside(img, ddir, written) -> str:
    """The name by which a material file in ``ddir`` refers to the image ``img``: its file name,
    after copying it there (``written`` gets the copy; never more readable than ``img``), unless
    another file of that name is there already, which is never overwritten: then a path relative
    to ``ddir``."""
    target = os.path.join(ddir, os.path.basename(img))
    if os.path.abspath(img) == os.path.abspath(target):
        return os.path.basename(img)
    if not os.path.lexists(target):
        with open_regular(img, "texture image", ImageError) as inp, \
                atomic_write(target, "wb", perms=file_perms(img)) as out:
            shutil.copyfileobj(inp, out)
        written.append(target)
        return os.path.basename(img)
    if os.path.isfile(target) and os.path.getsize(target) == os.path.getsize(img):
        with open(target, "rb") as a, open(img, "rb") as b:
            if a.read() == b.read():
                return os.path.basename(img)
    return os.path.relpath(os.path.abspath(img), ddir).replace(os.sep, "/")


def _material_line(parts) -> str | None:
    """A non-image statement as we write it: ``newmtl NAME`` and numeric statements; None for
    anything else (comments, unknown statements, values that are not numbers)."""
    key = parts[0].lower()
    if key == "newmtl" and len(parts) > 1 and _NAME.match(" ".join(parts[1:])):
        return "newmtl " + " ".join(parts[1:])
    if key in _NUMERIC and len(parts) > 1:
        try:
            return parts[0] + " " + " ".join(f"{float(v):.9g}" for v in parts[1:])
        except ValueError:
            return None
    return None


def copy_material_library(src, dst) -> tuple[list[str], list[tuple[str, str]]]:
    """Write the material library ``dst`` from ``src`` (see the module), with the images kept
    copied beside it: an image statement names the copy, or where a different file of that
    name is there already, the image by a relative path (nothing is overwritten). Image
    statements of skipped files are left out.

    Returns
    -------
    (written, skipped)
        The files written (``dst`` first), and ``(name, why)`` of every file skipped.
    """
    src, dst = os.fspath(src), os.fspath(dst)
    sdir, ddir = os.path.dirname(os.path.abspath(src)), os.path.dirname(os.path.abspath(dst))
    written: list[str] = []
    skipped: list = []
    out = ["# CrossLift: the input's materials"]
    seen: dict = {}  # an image named by several materials is checked once
    for line in _lines(src):
        parts = line.split()
        if not parts:
            continue
        if not _image_statement(parts):
            kept = _material_line(parts)
            if kept is not None:
                out.append(kept)
            continue
        if parts[-1] not in seen:
            seen[parts[-1]] = image_file(parts[-1], sdir)
        img, why = seen[parts[-1]]
        if img is None:
            skipped.append((parts[-1], why))
            continue
        opts = [t for t in parts[1:-1] if _OPTION.match(t)]
        out.append(" ".join([parts[0], *opts, _image_beside(img, ddir, written)]))
    with atomic_write(dst) as fh:
        fh.write("\n".join(out) + "\n")
    return [dst] + written, skipped


def skipped_line(what: str, skipped) -> str:
    """One line naming the files skipped (``(name, why)`` pairs), at most five of them."""
    shown = ", ".join(f"{n} ({why})" for n, why in skipped[:5])
    more = f" and {len(skipped) - 5} more" if len(skipped) > 5 else ""
    s = "s" if len(skipped) > 1 else ""
    return f"{what}: skipped {len(skipped)} file{s}, only images inside its folder are used: {shown}{more}"
