"""``.npz`` archives written with fast compression.

``np.savez_compressed`` deflates at zlib's default level 6; on a field of a million faces that
takes seconds for files a few percent smaller than level 1 gives (measured in
``benchmarks/README.md``, "Scale"). The archive is an ordinary ``.npz``: ``np.load`` reads it.
"""

from __future__ import annotations

import zipfile
from typing import IO

import numpy as np

__all__ = ["save_npz"]

# zlib level: 1 is several times faster than 6 at a few percent more bytes
COMPRESS_LEVEL = 1


def save_npz(fh: IO[bytes], level: int = COMPRESS_LEVEL, **arrays: np.ndarray | np.generic) -> None:
    """Write ``arrays`` to the open binary file ``fh`` as a compressed ``.npz`` (as
    ``np.savez_compressed``, at zlib ``level``)."""
    with zipfile.ZipFile(fh, mode="w", compression=zipfile.ZIP_DEFLATED, compresslevel=level,
                         allowZip64=True) as zf:
        for name, value in arrays.items():
            # force_zip64: an array over 2 GiB would otherwise not fit the entry header
            with zf.open(name + ".npy", mode="w", force_zip64=True) as out:
                np.lib.format.write_array(out, np.asanyarray(value), allow_pickle=False)
