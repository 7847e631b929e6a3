"""Images: the one PNG writer and the one image reader of the package."""

from __future__ import annotations

import os
import warnings

import cv2
import numpy as np
from PIL import Image

from crosslift.errors import ImageError
from crosslift.io.atomic import atomic_write
from crosslift.io.paths import StrPath, open_regular

# the largest render is 8192^2 (crosslift.limits.MAX_RESOLUTION); a texture or guidance image up
# to 16384^2 is read, anything larger (a decompression bomb) is refused before decoding
MAX_SIDE = 16384
MAX_PIXELS = MAX_SIDE * MAX_SIDE


def read_image(path: StrPath, what: str = "image", over_white: bool = True) -> np.ndarray:
    """Read an image file as (H, W, 3) uint8 RGB.

    Parameters
    ----------
    what : str
        What the image is, for the messages ("guidance image", "texture image").
    over_white : bool
        Put transparent pixels over white (guidance drawn on a transparent layer); False keeps
        the colour channels as they are (textures, whose alpha is not a background).

    Raises
    ------
    ImageError
        Missing or unreadable file, naming it.
    """
    path = os.fspath(path)
    if not os.path.exists(path) or os.path.isdir(path):
        raise ImageError(f"{what} not found: {path}; check the file name")
    try:
        # a named pipe or a device is refused, never read
        with open_regular(path, what, ImageError) as fh:
            return _decode(fh, path, what, over_white)
    except ImageError:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        raise ImageError(f"{what} {path} is too large to decode safely ({exc}); resize it to at most "
                         f"{MAX_SIDE}x{MAX_SIDE}") from exc
    except (OSError, ValueError, SyntaxError, EOFError) as exc:
        raise ImageError(f"cannot read {what} {path} ({exc}); save it as a PNG or JPEG file") from exc


def _decode(fh, path: str, what: str, over_white: bool) -> np.ndarray:
    """The image of the open file ``fh`` as :func:`read_image` returns it."""
    with warnings.catch_warnings():
        # PIL only warns between MAX_IMAGE_PIXELS and twice that; every oversized image is refused
        warnings.simplefilter("error", Image.DecompressionBombWarning)
        im = Image.open(fh)
    with im:
        w, h = im.size
        if w * h > MAX_PIXELS:
            raise ImageError(f"{what} {path} is {w}x{h} pixels, more than the {MAX_PIXELS:,} accepted; "
                             f"resize it to at most {MAX_SIDE}x{MAX_SIDE}")
        im.load()
        if over_white and (im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info)):
            rgba = np.asarray(im.convert("RGBA")).astype(np.float64)
            a = rgba[..., 3:4] / 255.0
            return np.rint(rgba[..., :3] * a + 255.0 * (1 - a)).astype(np.uint8)
        if im.mode in ("I;16", "I;16B", "I;16L", "I"):
            # 16-bit grey: scale to 8 bits instead of clipping
            a = np.asarray(im).astype(np.float64)
            a = np.rint(255.0 * a / max(a.max(), 1.0)).astype(np.uint8)
            return np.repeat(a[..., None], 3, axis=2)
        return np.asarray(im.convert("RGB")).copy()


def save_png(path: StrPath, image: np.ndarray, perms: int = 0o666) -> None:
    """Write an RGB (H, W, 3), RGBA (H, W, 4) or grey (H, W) uint8 image as PNG, atomically
    (temporary file + rename), with at most the permissions ``perms`` (a copy of a user's image
    passes that image's: :func:`crosslift.io.atomic.file_perms`)."""
    im = np.asarray(image)
    if im.dtype != np.uint8 or im.ndim not in (2, 3) or (im.ndim == 3 and im.shape[2] not in (3, 4)):
        raise ValueError(f"save_png needs an (H, W), (H, W, 3) or (H, W, 4) uint8 image, got {im.shape} {im.dtype}")
    if im.ndim == 3:
        im = cv2.cvtColor(np.ascontiguousarray(im), cv2.COLOR_RGB2BGR if im.shape[2] == 3 else cv2.COLOR_RGBA2BGRA)
    ok, buf = cv2.imencode(".png", im)
    if not ok:  # pragma: no cover - OpenCV fails only on invalid arrays, checked above
        raise ValueError("PNG encoding failed")
    with atomic_write(path, "wb", perms=perms) as fh:
        fh.write(buf.tobytes())
