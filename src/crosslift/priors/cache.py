"""Saving generated guidance images with their record, and reusing them on a re-run.

Every generative prior (``flux``, ``sd``, ``gemini``, ``openai``) is slow or costs money, so what it
generates is written to ``OUT/guidance/``: one PNG per image, named ``VIEW_sK.png`` (view name,
sample ``K``), and ``OUT/guidance/record.json``, which says what produced them::

    {"prior": "flux", "models": {...}, "prompt": "...", "parameters": {...}, "seeds": [...],
     "views": [{"name": "front", "shape": [512, 512], "digest": "..."}, ...],
     "images": [{"file": "front_s0.png", "view": 0, "name": "front", "sample": 0}, ...],
     "result": {...}}

``out_dir`` may also be the guidance folder itself (a path ending in ``guidance``): the files
then go directly into it.

On the next run the prior builds the same record (everything but ``images`` and ``result``,
which describe the output) and calls :func:`cached_guidance`: when the stored record matches it
and every listed image is readable and of the view's size, the images are loaded instead of
generated again. The ``views`` entries carry a digest of each view's input images, so a changed
mesh, camera or resolution regenerates. The record is written last, so a run that stopped
half-way is never reused.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable

import numpy as np

from crosslift.errors import InputError
from crosslift.io.atomic import atomic_write
from crosslift.io.images import read_image, save_png
from crosslift.io.jsonio import json_default
from crosslift.priors.base import Guidance, Prior
from crosslift.redact import redact_options
from crosslift.views.render import ViewInputs

__all__ = [
    "RECORD_NAME",
    "GUIDANCE_DIR",
    "view_entries",
    "record_key",
    "load_cached",
    "save_guidance",
    "cached_guidance",
    "GeneratedPrior",
]

GUIDANCE_DIR = "guidance"
RECORD_NAME = "record.json"
# keys that describe the output of a run, not what produced it: not compared by the cache check
_OUTPUT_KEYS = ("images", "result")


def view_entries(views: list[ViewInputs]) -> list[dict]:
    """Name, size and a SHA-1 digest of the input images (depth, normal, render, textured) of each view.

    Parameters
    ----------
    views : list of ViewInputs

    Returns
    -------
    list of dict
        ``{"name": str, "shape": [H, W], "digest": str}`` per view.
    """
    entries = []
    for v in views:
        h = hashlib.sha1()
        for img in (v.depth, v.normal, v.render, v.textured):
            if img is None:
                h.update(b"none")
                continue
            a = np.ascontiguousarray(img)
            h.update(repr((a.shape, a.dtype.str)).encode())
            h.update(a.tobytes())
        entries.append({"name": str(v.name), "shape": [int(s) for s in np.shape(v.depth)[:2]],
                        "digest": h.hexdigest()})
    return entries


def record_key(record: dict) -> str:
    """Canonical JSON of the part of ``record`` the cache check compares (tuples become lists)."""
    key = {k: v for k, v in redact_options(record).items() if k not in _OUTPUT_KEYS}
    return json.dumps(key, sort_keys=True, default=json_default)




def _guidance_dir(out_dir) -> str:
    """``out_dir/guidance``; ``out_dir`` itself when it already is a folder named ``guidance``
    (callers pass either the run's output folder or its guidance folder)."""
    out_dir = os.fspath(out_dir)
    if os.path.basename(os.path.normpath(out_dir)) == GUIDANCE_DIR:
        return out_dir
    return os.path.join(out_dir, GUIDANCE_DIR)


def load_cached(out_dir, record: dict, views: list[ViewInputs]) -> Guidance | None:
    """The guidance stored under ``out_dir`` when its record matches ``record``, else ``None``.

    Parameters
    ----------
    out_dir : path or None
        Output folder of the run (the images are in ``out_dir/guidance``).
    record : dict
        The record this run would write (``images``/``result`` are ignored).
    views : list of ViewInputs
        The views; a stored image whose size differs from its view's is a cache miss.

    Returns
    -------
    Guidance or None
    """
    if out_dir is None:
        return None
    gdir = _guidance_dir(out_dir)
    try:
        with open(os.path.join(gdir, RECORD_NAME), encoding="utf-8") as fh:
            stored = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(stored, dict) or record_key(stored) != record_key(record):
        return None
    images, view = [], []
    try:
        for entry in stored.get("images", []):
            i = int(entry["view"])
            img = read_image(os.path.join(gdir, entry["file"]), "cached guidance image", over_white=False)
            if i >= len(views) or img.shape[:2] != np.shape(views[i].depth)[:2]:
                return None
            images.append(img)
            view.append(i)
    except (OSError, KeyError, TypeError, ValueError):
        return None
    if not images:
        return None
    return Guidance(images=images, view=view, record=stored)


def save_guidance(out_dir, guidance: Guidance, views: list[ViewInputs]) -> Guidance:
    """Write the images of ``guidance`` as ``out_dir/guidance/VIEW_sK.png`` and then its record.

    Images listed in a previous record that this run does not write again are removed, so the
    folder holds exactly what ``record.json`` lists. ``guidance.record["images"]`` is filled in.

    Returns
    -------
    Guidance
        ``guidance`` itself.
    """
    gdir = _guidance_dir(out_dir)
    os.makedirs(gdir, exist_ok=True)
    old_files = set()
    try:
        with open(os.path.join(gdir, RECORD_NAME), encoding="utf-8") as fh:
            old_files = {e["file"] for e in json.load(fh).get("images", [])}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    counts: dict[int, int] = {}
    entries = []
    for img, i in zip(guidance.images, guidance.view):
        k = counts.get(i, 0)
        counts[i] = k + 1
        name = str(views[i].name)
        fname = f"{name}_s{k}.png"
        save_png(os.path.join(gdir, fname), np.asarray(img, dtype=np.uint8))
        entries.append({"file": fname, "view": int(i), "name": name, "sample": k})
    guidance.record["images"] = entries
    with atomic_write(os.path.join(gdir, RECORD_NAME), "w") as fh:
        json.dump(redact_options(guidance.record), fh, indent=2, sort_keys=True, default=json_default)
    for f in old_files - {e["file"] for e in entries}:
        # only plain names we wrote ourselves: never follow a path out of the folder
        if os.path.basename(f) == f:
            try:
                os.unlink(os.path.join(gdir, f))
            except OSError:
                pass
    return guidance


def cached_guidance(out_dir, record: dict, views: list[ViewInputs],
                    generate: Callable[[], Guidance]) -> Guidance:
    """Load the stored guidance when its record matches ``record``; else call ``generate`` and save.

    Parameters
    ----------
    out_dir : path or None
        Output folder; ``None`` generates without saving.
    record : dict
        What produces the images (prior, models, prompt, seeds, parameters, views).
    views : list of ViewInputs
    generate : callable () -> Guidance
        Produces the images; its ``record`` is replaced by a copy of ``record`` updated with any
        ``result`` entry it set (e.g. what an API answered about the images).

    Returns
    -------
    Guidance
    """
    hit = load_cached(out_dir, record, views)
    if hit is not None:
        # tells the pipeline to say that nothing was generated (not part of the stored record)
        hit.record = dict(hit.record, reused_from=_guidance_dir(out_dir))
        return hit
    g = generate()
    result = g.record.get("result") if isinstance(g.record, dict) else None
    g.record = dict(record)
    if result is not None:
        g.record["result"] = result
    if out_dir is not None:
        save_guidance(out_dir, g, views)
    return g


class GeneratedPrior(Prior):
    """A prior whose images a model makes (diffusion pipelines, image APIs): the views are
    checked, the request is described by :meth:`record`, and :func:`cached_guidance` reuses the
    images of a matching earlier record or calls :meth:`_generate`.

    A subclass names its common options in ``_OPTIONS`` and a model's own in
    :meth:`_extra_options`."""

    _OPTIONS: tuple[str, ...] = ()

    @classmethod
    def _extra_options(cls) -> tuple[str, ...]:
        return ()

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """The names of the options the prior takes."""
        return cls._OPTIONS + cls._extra_options()

    # a model draws each view on its own and may draw one that disagrees with the rest: view
    # RANSAC is on by default (FieldOptions.ransac "auto"; measured in benchmarks/README.md,
    # "Alignment: causes": it drops such a view and costs nothing when all views agree)
    view_ransac = True

    def guidance(self, views: list[ViewInputs], out_dir=None) -> Guidance:
        """``samples`` generated images per view; reused when cached.

        Parameters
        ----------
        views : list of ViewInputs
            What a view hands to the model: see the subclass.
        out_dir : path, optional
            Images and record go to ``out_dir/guidance``; a matching record there is reused.

        Returns
        -------
        Guidance
            ``images[j]`` (H, W, 3) uint8 at the size of view ``view[j]``.
        """
        if not views:
            raise InputError(f"prior '{self.name}' got no views to generate images for")
        for v in views:
            self.check_view(v)
        return cached_guidance(out_dir, self.record(views), views, lambda: self._generate(views))

    def check_view(self, view: ViewInputs) -> None:
        """Raise :class:`~crosslift.errors.InputError` for a view the model cannot take."""

    def record(self, views: list[ViewInputs]) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def _generate(self, views: list[ViewInputs]) -> Guidance:  # pragma: no cover - abstract
        raise NotImplementedError
