"""What one seamless map hands on to the next map of the same mesh (the studio's re-solve).

A stroke changes the field everywhere a little, but often leaves its singularities, its
matchings and the cut graph as they were. The seamless system's matrix then is the same: it
depends on the mesh, the cut, the matchings, the integer unknowns and the collapsed singularity
pairs (:func:`crosslift.quad.seamless.build_seamless_system`), not on the target gradients,
which are all that the field's directions and the curl reduction change. A :class:`MapMemo`
keeps, per digest of those inputs (:func:`map_key`), what is made from them alone: the
eliminated seam constraints, the :class:`~crosslift.quad.seamless.SeamlessSystem`'s matrices,
the factored relaxed system and the smoother of the even sizes
(:func:`crosslift.quad.equalize.equalize_scale`), and the Schur complement of the first rounding
pass with its inverse (:func:`crosslift.quad.rounding.round_and_stiffen`, unit weights; up to
:data:`crosslift.quad.rounding.MEMO_DENSE_MAX` integer unknowns, these are dense). Every
kept piece is what the same deterministic code computes from equal inputs, so a map made with
the memo is bit-identical to one made without it; any change of those inputs (a singularity
moved, another cut) gives another digest, and the map is made fresh.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["MapMemo", "MapState", "map_key", "MEMO_ENTRIES"]

#: maps kept (the count calibration's tries of one solve have other edge lengths, hence other
#: digests; the studio's next solve starts from the edge length the last one kept)
MEMO_ENTRIES = 3


@dataclass
class MapState:
    """The pieces of one seamless system that do not depend on its target gradients (filled as
    the map is made; None until then)."""

    P: Any = None
    free: np.ndarray | None = None
    n_pairs: int = 0
    nonintegral: int = 0
    system: Any = None  # SeamlessSystem (its targets are replaced on every use)
    relaxed: Any = None  # HermitianSolver of the relaxed map (equalize.relaxed_solver)
    smoother: Any = None  # equalize's face smoother
    schur: np.ndarray | None = None  # Schur complement of the integer unknowns, unit weights
    sigma: np.ndarray | None = None  # its regularized inverse (rounding.greedy_round)


class MapMemo:
    """The :class:`MapState` of the last few maps, by :func:`map_key`; ``hits`` and ``misses``
    count the maps that found theirs and those that did not."""

    def __init__(self, entries: int = MEMO_ENTRIES) -> None:
        self.entries = int(entries)
        self.states: OrderedDict[str, MapState] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def state(self, key: str) -> tuple[MapState, bool]:
        """``(state, found)``: the kept state of ``key``, or a new empty one kept under it."""
        if key in self.states:
            self.states.move_to_end(key)
            self.hits += 1
            return self.states[key], True
        self.misses += 1
        st = MapState()
        self.states[key] = st
        while len(self.states) > self.entries:
            self.states.popitem(last=False)
        return st, False

    def clear(self) -> None:
        self.states.clear()


def map_key(*parts) -> str:
    """A digest of arrays and numbers (dtype and shape included)."""
    h = hashlib.sha1()
    for p in parts:
        a = np.ascontiguousarray(p)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()
