"""Colour maps of the pictures, in numpy alone.

Two maps serve every picture: the diverging ``coolwarm`` map of the paper's scaled-Jacobian
figure (Moreland 2009, "Diverging Color Maps for Scientific Visualization"), and the n-RoSy hue
wheel of the direction pictures. They are here so that matplotlib is not a dependency; any other
matplotlib colour map name works when matplotlib is installed.
"""

from __future__ import annotations

import numpy as np

from crosslift.errors import require

# coolwarm sampled at 33 equally spaced points (8-bit sRGB); piecewise-linear interpolation
# between them stays within 4 levels (one step of matplotlib's 256-entry table) of matplotlib.
_COOLWARM = np.array([
    [59, 76, 192], [68, 90, 204], [78, 104, 216], [88, 117, 225], [98, 130, 234], [108, 143, 241],
    [119, 154, 247], [130, 166, 251], [141, 176, 254], [152, 185, 255], [163, 194, 254], [174, 201, 252],
    [185, 208, 249], [195, 213, 244], [204, 217, 237], [213, 219, 229], [221, 220, 220], [229, 216, 209],
    [236, 211, 197], [241, 204, 184], [245, 196, 172], [247, 186, 159], [247, 176, 147], [246, 165, 134],
    [244, 152, 122], [240, 139, 110], [235, 125, 98], [228, 110, 86], [221, 95, 75], [212, 78, 65],
    [202, 59, 55], [190, 36, 46], [180, 4, 38]], dtype=np.float64)


def colormap(t, name: str = "coolwarm") -> np.ndarray:
    """RGB in [0, 1] of the colour map ``name`` at ``t`` in [0, 1]; (..., 3) float64.

    Raises
    ------
    DependencyError
        A map other than ``coolwarm`` without matplotlib installed.
    """
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
    if name == "coolwarm":
        x = np.linspace(0.0, 1.0, len(_COOLWARM))
        return np.stack([np.interp(t, x, _COOLWARM[:, c]) for c in range(3)], axis=-1) / 255.0
    matplotlib = require("matplotlib", "viz", f"the colour map '{name}'")
    return matplotlib.colormaps[name](t)[..., :3]


def hsv_to_rgb(hsv) -> np.ndarray:
    """(..., 3) HSV in [0, 1] to RGB in [0, 1] (the hexcone model of Smith 1978)."""
    hsv = np.asarray(hsv, dtype=np.float64)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    i = np.floor(h * 6.0)
    f = h * 6.0 - i
    p, q, t = v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f))
    i = i.astype(np.int64) % 6
    choices = [np.stack(c, axis=-1) for c in ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))]
    out = np.zeros(hsv.shape, dtype=np.float64)
    for k, c in enumerate(choices):
        out = np.where((i == k)[..., None], c, out)
    return out
