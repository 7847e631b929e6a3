"""The ``images`` prior: the user's own guidance images, one (or more) per view.

The folder is laid out like the output of ``crosslift render MESH -o DIR``: for every view
``VIEW`` (``left``, ..., ``bottom``, ``fib00``, ...) a file ``VIEW_guidance.png`` (``.jpg``,
``.jpeg`` and ``.webp`` are accepted too) drawn over the view's render, of the same size. Any image
that shows the quad lines as dark strokes on a light surface works: the output of an image model,
a painting, hand-drawn coarse lines over ``VIEW_render.png``. More samples of one view may be
added as ``VIEW_guidance_1.png``, ``VIEW_guidance_2.png``, ...; each becomes its own constraint
set. For the 6 canonical views a single 3 x 2 grid ``grid_guidance.png`` (layout of
:data:`crosslift.views.grid.GRID_LAYOUT`) may replace the per-view files; it is resized to the grid
size first, as a model may return another size.

When the folder holds the ``cameras.json`` that ``crosslift render`` wrote, its cameras must be
the ones of the current run (same up axis, resolution, margin), otherwise the images were drawn
from other viewpoints and would guide the wrong way.
"""

from __future__ import annotations

import glob
import os
import re
import warnings

import numpy as np

from crosslift.errors import ImageError, InputError
from crosslift.io.images import read_image
from crosslift.priors.base import Guidance, Prior, register_prior
from crosslift.views.cameras import CANONICAL_NAMES, load_cameras
from crosslift.views.grid import split_grid
from crosslift.views.render import ViewInputs

__all__ = ["ImagesPrior", "EXTENSIONS"]

EXTENSIONS = (".png", ".jpg", ".jpeg", ".webp")


def _find(directory: str, stem: str) -> str | None:
    for ext in EXTENSIONS:
        for e in (ext, ext.upper()):
            p = os.path.join(directory, stem + e)
            if os.path.isfile(p):
                return p
    return None


def _samples(directory: str, name: str) -> list[str]:
    """``VIEW_guidance.*`` then ``VIEW_guidance_K.*`` in order of ``K``."""
    out = []
    first = _find(directory, f"{name}_guidance")
    if first:
        out.append(first)
    pat = re.compile(re.escape(name) + r"_guidance_(\d+)\.(png|jpe?g|webp)$", re.IGNORECASE)
    extra = []
    for p in glob.glob(os.path.join(glob.escape(directory), f"{glob.escape(name)}_guidance_*")):
        m = pat.match(os.path.basename(p))
        if m:
            extra.append((int(m.group(1)), p))
    out += [p for _, p in sorted(extra)]
    return out


def is_blank(img: np.ndarray) -> bool:
    """A single colour (within 8 grey levels): a view the user left undrawn."""
    return int(img.max()) - int(img.min()) < 8


def _check_image(img: np.ndarray, path: str, shape) -> np.ndarray:
    """The image when it has the view's size (an ImageError otherwise); blank images pass, the
    caller leaves them out."""
    H, W = shape
    if img.shape[:2] != (H, W):
        raise ImageError(f"{path} is {img.shape[1]}x{img.shape[0]} pixels but the view is rendered at {W}x{H}; "
                         f"resize it to {W}x{H} or render the views with --resolution {img.shape[1]}")
    return img


def _check_cameras(directory: str, views: list[ViewInputs]) -> None:

    path = os.path.join(directory, "cameras.json")
    if not os.path.isfile(path):
        return
    try:
        stored = {c.name: c for c in load_cameras(path)}
    except InputError as exc:
        raise ImageError(f"{path} cannot be read ({exc}); delete it or re-create the folder with "
                         "'crosslift render'") from exc
    for v in views:
        c = stored.get(v.name)
        cam = v.camera
        if c is None:
            continue
        same = ((c.width, c.height) == (cam.width, cam.height)
                and np.allclose([c.fx, c.fy, c.cx, c.cy], [cam.fx, cam.fy, cam.cx, cam.cy], rtol=1e-6)
                and np.allclose(c.world_to_camera, cam.world_to_camera, rtol=1e-6,
                                atol=1e-9 * max(1.0, float(np.abs(cam.world_to_camera).max()))))
        if not same:
            raise ImageError(f"the guidance images in {directory} were drawn for other cameras (view '{v.name}' "
                             f"differs from {path}); use the same --up, --resolution and mesh as the "
                             "'crosslift render' that made the folder")


@register_prior("images")
class ImagesPrior(Prior):
    """Guidance images read from a folder (see the module docstring).

    Parameters
    ----------
    directory : path
        Folder with ``VIEW_guidance.png`` files (or ``grid_guidance.png``).
    allow_missing : bool
        Skip views without an image instead of failing (at least one image is needed).
    check_cameras : bool
        Compare the folder's ``cameras.json`` with the current cameras.
    """

    redraws = False  # the images are what they are

    def __init__(self, directory, allow_missing: bool = False, check_cameras: bool = True):
        if directory is None:
            raise ImageError("the images prior needs a folder of VIEW_guidance.png files (--images DIR)")
        self.directory = os.fspath(directory)
        self.allow_missing = bool(allow_missing)
        self.check_cameras = bool(check_cameras)

    def guidance(self, views: list[ViewInputs], out_dir: str | None = None) -> Guidance:
        """Read, check and return the images of ``views``.

        Raises
        ------
        ImageError
            Missing folder, missing views, unreadable, blank or wrongly sized images, or a
            folder made for other cameras; the message names the file and the fix.
        """

        d = self.directory
        if not os.path.isdir(d):
            raise ImageError(f"guidance folder not found: {d}; create it with 'crosslift render MESH -o {d}' "
                             "and add one VIEW_guidance.png per view")
        if self.check_cameras:
            _check_cameras(d, views)
        grid_path = _find(d, "grid_guidance")
        grid = None
        images, index, files, missing, blank = [], [], [], [], []
        for i, v in enumerate(views):
            shape = v.depth.shape[:2]
            paths = _samples(d, v.name)
            if not paths and grid_path and v.name in CANONICAL_NAMES:
                if grid is None:
                    grid = split_grid(read_image(grid_path, "grid guidance image"), shape)
                img = _check_image(grid[v.name], f"{grid_path} ({v.name} view)", shape)
                if is_blank(img):
                    blank.append(f"{grid_path} ({v.name} view)")
                    continue
                images.append(img)
                index.append(i)
                files.append(f"{os.path.basename(grid_path)}:{v.name}")
                continue
            if not paths:
                missing.append(v.name)
                continue
            for p in paths:
                img = _check_image(read_image(p, "guidance image"), p, shape)
                if is_blank(img):
                    blank.append(p)
                    continue
                images.append(img)
                index.append(i)
                files.append(os.path.basename(p))
        # a view left undrawn gives no constraints (users and the studio often leave some);
        # only guidance with nothing drawn at all is an error
        if blank and not images and not missing:
            raise ImageError(f"every guidance image is blank (a single colour), e.g. {blank[0]}; draw the quad "
                             "lines as dark strokes over the view's render")
        for p in blank:
            warnings.warn(f"{p} is blank (a single colour); that view gives no constraints", UserWarning, stacklevel=2)
        if missing and (not self.allow_missing or not images):
            want = ", ".join(f"{n}_guidance.png" for n in missing)
            raise ImageError(f"no guidance image for view(s) {', '.join(missing)} in {d}: add {want} "
                             f"(same size as {missing[0]}_render.png from 'crosslift render')"
                             + ("" if self.allow_missing else ", or leave those views out with --views"))
        record = dict(prior="images", directory=os.path.abspath(d), files=files, missing=missing, blank=blank)
        return Guidance(images=images, view=index, record=record)
