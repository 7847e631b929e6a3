"""Grain boundaries by held feature loops: where a field that follows its guidance meets a closed
loop of held feature edges (a rim) at an angle, a strip of singularity pairs lets the grid turn.

A rim held on quad edges makes the grid's period around it ``(N, 0)``; a body whose field runs at
an angle ``delta`` to the rim (a barber pole's helical stripes) wants the period turned by
``delta``. Between them the map needs singularities whose index sums to 0: a row of dislocations
(+1/4 / -1/4 pairs), as in a crystal's tilt grain boundary. Without them the map shears the whole
body instead (the barber pole: parallelograms of 45 degrees, mean SJ 0.71).

:func:`transition_constraints` writes that row into hard constraints of the field, on each side
of every closed held loop where the field turns by at least :data:`MIN_TURN_DEG`:

- a band of ``band`` quads by the loop follows the loop (the smoothest field with the loop's
  own constraints only);
- the strip of one quad after it turns half way to the field beyond it, either the short way
  (``delta / 2``) or the long way (``(delta -+ 90) / 2``) in segments alternating along the loop.
  Where a segment ends the frames on the strip differ by 45 degrees and the comb gives the
  vertex there index +1/4 or -1/4: one dislocation per pair of segments.

The count of dislocations is that of an unstrained boundary: the grid lines of the field beyond
cross the loop ``|cos delta| + |sin delta|`` times per quad edge, those by the loop once, and each
dislocation ends one line; the long-way share of the loop is ``|sin delta| / (|cos delta| +
|sin delta|)`` (the lines of the other family). Measured on the barber pole
(benchmarks/README.md, "Texture-aligned quads by held rims").
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from crosslift.core.topology import EdgeTopology

__all__ = ["transition_constraints", "MIN_TURN_DEG", "TRANSITION_BAND", "MIN_COHERENCE", "LONG_HALF"]

#: a loop whose neighbouring field turns less than this (degrees) gets no strip: the shear it
#: leaves costs little, the pairs cost irregular vertices (tests/field/test_transitions.py's
#: cylinder, mean SJ without / with the strips: 8 degrees 0.978 / 0.981, 10 degrees 0.971 / -,
#: 12 degrees 0.961 / 0.985, 15 degrees 0.948 / 0.984)
MIN_TURN_DEG = 10.0
#: quads between the loop and the strip (on the barber pole: 1.5 gave mean SJ 0.982, 1 0.962,
#: 0.5 0.976 at an edge of 0.12; the strip needs room for the grid by the rim to settle)
TRANSITION_BAND = 1.5
#: the turn must be the same all along the loop: ``|sum z| / sum |z|`` of the relative power values
#: beyond the strip at least this (a field with singularities there, or guidance that turns
#: along the loop, has no one turn to make; the barber pole's body: 1.00)
MIN_COHERENCE = 0.8
#: the long way's share turned on the strip (below 1/2, see :func:`transition_constraints`)
LONG_HALF = 0.45


def _loops(topo: EdgeTopology, edges: np.ndarray, n_vertices: int) -> list:
    """The closed loops among ``edges`` (indices into ``topo.edges``): for each, its vertices in
    order. Chains with ends or branches are left out (only a loop fixes the period)."""
    e = topo.edges[edges]
    deg = np.bincount(e.ravel(), minlength=n_vertices)
    G = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    n, label = connected_components(G + G.T, directed=False)
    elabel = label[e[:, 0]]
    out = []
    nbr: dict[int, list[int]] = {}
    for a, b in e:
        nbr.setdefault(int(a), []).append(int(b))
        nbr.setdefault(int(b), []).append(int(a))
    for c in np.unique(elabel):
        vs = np.unique(e[elabel == c])
        if len(vs) < 3 or np.any(deg[vs] != 2):
            continue
        order = [int(vs[0])]
        prev = -1
        while True:
            nxt = [w for w in nbr[order[-1]] if w != prev]
            prev = order[-1]
            if nxt[0] == order[0]:
                break
            order.append(nxt[0])
        out.append(np.asarray(order, dtype=np.int64))
    return out


def transition_constraints(V: np.ndarray, F: np.ndarray, topo: EdgeTopology, power: np.ndarray,
                           loop_field: np.ndarray, held_edges: np.ndarray, h: float,
                           band: float = TRANSITION_BAND, min_turn_deg: float = MIN_TURN_DEG):
    """Hard constraints ``(faces, values, info)`` that put a grain boundary by each closed loop of
    ``held_edges`` where ``power`` turns away from it (see the module docstring).

    Parameters
    ----------
    V, F, topo
        The mesh and its :func:`crosslift.core.topology.edge_topology`.
    power : (m,) complex128
        The field (unit-ish power values ``u**4``) as solved with the loops held.
    loop_field : (m,) complex128
        The smoothest field with only the loops' own hard constraints: the direction "along the
        loop" carried onto the faces near it.
    held_edges : (k,) int64
        Edge indices held on quad edges.
    h : float
        The quad edge length.

    Returns
    -------
    faces : (c,) int64, values : (c,) complex128 (unit power values), info : dict
        Empty arrays when no loop needs a strip; ``info`` lists per loop side the turn (degrees)
        and the dislocations asked for; a side whose field beyond turns unevenly along the loop
    (coherence below :data:`MIN_COHERENCE`) gets none.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    held = np.asarray(held_edges, dtype=np.int64)
    info: dict = {"sides": []}
    empty = (np.zeros(0, np.int64), np.zeros(0, np.complex128), info)
    if len(held) == 0:
        return empty
    loops = _loops(topo, held, len(V))
    if not loops:
        return empty
    # sides: the face regions the held edges separate
    cut = np.zeros(len(topo.edges), dtype=bool)
    cut[held] = True
    inner = np.flatnonzero(topo.interior & ~cut)
    f0, f1 = topo.edge_faces[inner, 0], topo.edge_faces[inner, 1]
    A = sp.coo_matrix((np.ones(len(inner)), (f0, f1)), shape=(len(F), len(F)))
    _, region = connected_components(A + A.T, directed=False)
    # distance along the edges from every loop vertex, and the loop vertex it is measured from
    e = topo.edges
    ln = np.linalg.norm(V[e[:, 1]] - V[e[:, 0]], axis=1)
    G = sp.coo_matrix((np.r_[ln, ln], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
                      shape=(len(V), len(V))).tocsr()
    src = np.concatenate(loops)
    dist, _, source = dijkstra(G, indices=src, min_only=True, limit=(band + 4.0) * h, return_predecessors=True)
    # per loop vertex: its loop and its arc length along it
    loop_of = np.full(len(V), -1)
    arc = np.zeros(len(V))
    lengths = []
    for k, lp in enumerate(loops):
        seg = np.linalg.norm(V[np.roll(lp, -1)] - V[lp], axis=1)
        loop_of[lp] = k
        arc[lp] = np.r_[0.0, np.cumsum(seg)[:-1]]
        lengths.append(float(seg.sum()))
    # per face: the corner nearest a loop decides its distance and its loop position
    fd = dist[F]
    j = np.argmin(fd, axis=1)
    rows = np.arange(len(F))
    dface = fd.mean(axis=1)
    fsrc = source[F[rows, j]]
    ok = np.isfinite(dface) & (fsrc >= 0)
    floop = np.where(ok, loop_of[np.maximum(fsrc, 0)], -1)
    fs = np.where(ok, arc[np.maximum(fsrc, 0)], 0.0)
    rel = np.asarray(power) * np.conj(loop_field)
    faces, values = [], []
    for k, L in enumerate(lengths):
        for r in np.unique(region[floop == k]):
            mine = (floop == k) & (region == r)
            beyond = mine & (dface >= (band + 1.0) * h) & (dface < (band + 3.0) * h)
            if not np.any(beyond):
                continue
            z = rel[beyond].sum()
            if abs(z) < 1e-12:
                continue
            coherence = float(abs(z) / np.abs(rel[beyond]).sum())
            delta = float(np.angle(z)) / 4.0  # (-45, 45] degrees
            turn = abs(np.degrees(delta))
            ad = abs(delta)
            n_disl = int(round(L / h * (np.cos(ad) + np.sin(ad) - 1.0)))
            side = {"loop": k, "turn_deg": round(turn, 2), "coherence": round(coherence, 3), "dislocations": 0}
            info["sides"].append(side)
            if turn < min_turn_deg or n_disl < 1 or coherence < MIN_COHERENCE:
                continue
            side["dislocations"] = n_disl
            period = L / n_disl
            long_share = np.sin(ad) / (np.cos(ad) + np.sin(ad))
            near = mine & (dface < band * h)
            strip = mine & (dface >= band * h) & (dface < (band + 1.0) * h)
            phase = (fs[strip] / period) % 1.0
            # the long way a little short of half: the two halves 45 degrees apart exactly would
            # leave the matching between them to rounding noise
            half = np.where(phase < long_share, LONG_HALF * (delta - np.sign(delta) * np.pi / 2), delta / 2)
            lf = loop_field / np.maximum(np.abs(loop_field), 1e-300)
            faces += [np.flatnonzero(near), np.flatnonzero(strip)]
            values += [lf[near], lf[strip] * np.exp(4j * half)]
    if not faces:
        return empty
    return np.concatenate(faces), np.concatenate(values), info
