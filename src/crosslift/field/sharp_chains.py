"""Sharp feature chains: which sharp edges of a mesh are real features (CAD rims, creases) and
which are noise, decided from the mesh alone.

The paper constrains every edge sharper than 35 degrees (appendix, "Sharp Edge Constraints"),
which is right for CAD models and wrong for scans, where single noisy edges pass the threshold
here and there. A feature is a *line*: the sharp edges are joined into chains (at vertices where
exactly two sharp edges meet and the line turns smoothly), and a chain counts as a feature when
it is long compared with the quad size, bends the same way along its length (all convex or all
concave) and keeps its angle (noise flickers around the threshold). Only those chains are
constrained by default (:func:`choose_sharp_edges`); ``--sharp-edges DEG`` keeps the paper's rule
of every edge above DEG, ``--sharp-edges 0`` constrains none.

A low-poly mesh (a box-modelled head, a game asset) is the other way round: its facets are larger
than the quads, so every crease is a fold the quads see, and most of its bending sits on them
(:func:`faceted_share`). There the default is the paper's rule too, every edge above 35 degrees,
as guides of the field: a network of creases meeting at all angles cannot be held on the integer
iso-lines of one map (on suzanne every attempt tore it), so the quads follow them without being
pinned to them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from crosslift.core.geometry import dihedral_angles
from crosslift.core.topology import EdgeTopology, edge_topology
from crosslift.field.constraints import edge_constraints
from crosslift.field.constraints import sharp_edges as edges_above
from crosslift.field.power_field import PowerFieldSolver
from crosslift.field.singularities import vertex_indices

# defaults of the automatic choice (measured in benchmarks/README.md, "Sharp features"): the rims
# of CAD parts are long chains whose angle hardly changes from one edge to the next; the longest
# chains of organic meshes are short and their angle wanders
SHARP_ANGLE = 35.0  # degrees, the paper's threshold
# a chain shorter than this many quad edges is at most a notch in a few quads: constraining it
# buys no visible rim and pins the field for nothing; CAD rims span many quads
MIN_CHAIN_QUADS = 4.0
# and at least this many mesh edges: fewer say nothing about how steady the angle is (on the
# coarse organic meshes a mesh edge is up to two quad edges long)
MIN_CHAIN_EDGES = 10
# the line may turn at most this much from one edge to the next inside a chain (a zigzag of
# noisy edges breaks into single edges, a polygonal rim of 16 segments turns by 22.5)
MAX_TURN = 40.0
# share of a chain's length bending the same way (convex or concave); noise is a mix
MIN_SIGN_AGREEMENT = 0.9
# median change of the angle from one edge to the next over the chain's median angle: a
# crease keeps its angle or changes it slowly, noise flickers
MAX_ROUGHNESS = 0.02
# a mesh is faceted at the quad scale when at least this share of its bending (the sum of length
# times |dihedral angle| over the interior edges, quad.size's k) lies on sharp edges at least
# FACET_EDGE_QUADS quad edges long: the low-poly suzanne has 0.70; the organic and CAD meshes of
# ../shared at most 0.32 (horse_quad 0.32, cow 0.31, bunny 0.14, fandisk 0.00: its rims are
# finer than the quads) (benchmarks/README.md, "Faceted meshes")
FACETED_SHARE = 0.5
FACET_EDGE_QUADS = 1.0
# two held chains closer than this many quad edges along most of their length (the two rims of
# a chamfer, a step or a thin rib narrower than a quad) cannot both lie on integer iso-lines of
# one map without the strip between them rounding to no width (its triangles collapse and the
# map folds where the strip ends: the holes idler_riser, octagonal_pocket and featuretype had)
# or to a whole quad: the shorter of the two is let go (:func:`crowded_chains`); the paper is
# silent, 1.0 is the width below which the nearest integer width can be 0
CROWDED_QUADS = 1.0
# share of a chain's length (away from the vertices where chains meet) that must be that close
# to another held chain for it to be let go: a rim passing another one at a corner is not a strip
CROWDED_SHARE = 0.5
# rounds of release_forced_singularities: the guides within 1, 2, 3 rings of a forced singularity
RELEASE_ROUNDS = 3


@dataclass
class SharpChains:
    """Chains of sharp edges.

    Attributes
    ----------
    edges : (s,) int64
        The sharp edges (indices into ``topo.edges``), grouped by chain.
    chain : (s,) int64
        Chain of each of them (0 .. c-1).
    length : (c,) float64
        World length of every chain.
    median_angle : (c,) float64
        Median |dihedral angle| of every chain in degrees.
    sign_agreement : (c,) float64
        Share of the length on the majority side (convex or concave).
    closed : (c,) bool
        The chain is a loop.
    roughness : (c,) float64
        Median change of the |dihedral angle| from one edge to the next, over the median angle
        (0 for a chain of one edge).
    """

    edges: np.ndarray
    chain: np.ndarray
    length: np.ndarray
    median_angle: np.ndarray
    sign_agreement: np.ndarray
    closed: np.ndarray
    roughness: np.ndarray

    def __len__(self) -> int:
        return len(self.length)

    def chain_edges(self, k: int) -> np.ndarray:
        return self.edges[self.chain == k]


def sharp_chains(V: np.ndarray, F: np.ndarray, angle_deg: float = SHARP_ANGLE, max_turn: float = MAX_TURN,
                 topo: EdgeTopology | None = None, ang: np.ndarray | None = None) -> SharpChains:
    """Join the edges sharper than ``angle_deg`` into chains.

    Two sharp edges belong to one chain when they share a vertex that no other sharp edge
    touches and the line turns there by at most ``max_turn`` degrees; vertices where three or
    more sharp edges meet (box corners) end the chains that meet there.

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    angle_deg : float
    max_turn : float
    topo : EdgeTopology, optional
    ang : (e,) float64, optional
        The signed dihedral angles of ``topo.edges`` (:func:`crosslift.core.geometry.dihedral_angles`),
        when already computed.

    Returns
    -------
    SharpChains
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    topo = topo if topo is not None else edge_topology(F, len(V))
    ang = dihedral_angles(V, F, topo) if ang is None else ang
    sharp = np.flatnonzero(topo.interior & (np.abs(ang) > np.deg2rad(angle_deg)))
    s = len(sharp)
    if s == 0:
        z = np.zeros(0)
        return SharpChains(sharp, np.zeros(0, np.int64), z, z, z, np.zeros(0, bool), z)
    ends = topo.edges[sharp]  # (s, 2)
    deg = np.bincount(ends.ravel(), minlength=len(V))
    # each vertex of sharp-degree 2 joins its two edges: the pairs (edge slot, edge slot)
    slot_v = ends.ravel()
    slot_e = np.repeat(np.arange(s), 2)
    order = np.argsort(slot_v, kind="stable")
    sv, se = slot_v[order], slot_e[order]
    first = np.r_[True, sv[1:] != sv[:-1]]
    start = np.flatnonzero(first)
    two = start[deg[sv[start]] == 2]
    a, b, v = se[two], se[two + 1], sv[two]
    # turn at v: angle between the incoming and the outgoing direction
    da = V[v] - V[np.where(ends[a, 0] == v, ends[a, 1], ends[a, 0])]
    db = V[np.where(ends[b, 0] == v, ends[b, 1], ends[b, 0])] - V[v]
    cos = np.einsum("ij,ij->i", da, db) / np.maximum(
        np.linalg.norm(da, axis=1) * np.linalg.norm(db, axis=1), 1e-300)
    join = cos >= np.cos(np.deg2rad(max_turn))
    a, b = a[join], b[join]
    g = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(s, s))
    n_chains, label = connected_components(g, directed=False)
    label = label.astype(np.int64)
    # roughness: how much the angle changes from one edge to the next, per chain
    step = np.abs(np.abs(ang[sharp[a]]) - np.abs(ang[sharp[b]]))
    chains = _chain_stats(V, topo, sharp, label, n_chains, ang)
    chains.roughness = _median_by(label[a], np.rad2deg(step), n_chains) / np.maximum(chains.median_angle, 1e-300)
    return chains


def _median_by(label, x, n):
    """(n,) median of ``x`` per label (0 where a label has none)."""
    out = np.zeros(n)
    order = np.argsort(label, kind="stable")
    label, x = label[order], x[order]
    bounds = np.searchsorted(label, np.arange(n + 1))
    for k in np.flatnonzero(np.diff(bounds) > 0):
        out[k] = np.median(x[bounds[k]:bounds[k + 1]])
    return out


def _chain_stats(V, topo, sharp, label, n_chains, ang) -> SharpChains:
    """Length, median angle, sign agreement and closedness per chain (edges grouped by chain)."""
    order = np.argsort(label, kind="stable")
    sharp, label = sharp[order], label[order]
    e = topo.edges[sharp]
    ln = np.linalg.norm(V[e[:, 1]] - V[e[:, 0]], axis=1)
    length = np.bincount(label, weights=ln, minlength=n_chains)
    deg_ang = np.rad2deg(np.abs(ang[sharp]))
    convex = np.bincount(label, weights=ln * (ang[sharp] > 0), minlength=n_chains)
    agree = np.maximum(convex, length - convex) / np.maximum(length, 1e-300)
    bounds = np.searchsorted(label, np.arange(n_chains + 1))
    med = np.zeros(n_chains)
    closed = np.zeros(n_chains, dtype=bool)
    for k in range(n_chains):
        med[k] = np.median(deg_ang[bounds[k]:bounds[k + 1]])
        ek = e[bounds[k]:bounds[k + 1]]
        # a loop: every vertex of the chain is used twice within it
        closed[k] = len(ek) > 2 and np.all(np.bincount(ek.ravel())[np.unique(ek)] == 2)
    return SharpChains(sharp, label, length, med, agree, closed, np.zeros(n_chains))


def chain_ends(chains: SharpChains, topo: EdgeTopology) -> list:
    """The end vertices of every chain (none for a loop): vertices used by one of its edges."""
    out = []
    for k in range(len(chains)):
        ek = topo.edges[chains.chain_edges(k)].ravel()
        v, c = np.unique(ek, return_counts=True)
        out.append(v[c == 1])
    return out


def feature_chains(chains: SharpChains, h: float, topo: EdgeTopology, min_quads: float = MIN_CHAIN_QUADS,
                   min_edges: int = MIN_CHAIN_EDGES, min_sign_agreement: float = MIN_SIGN_AGREEMENT,
                   max_roughness: float = MAX_ROUGHNESS) -> np.ndarray:
    """(c,) bool: the chains that are features at the quad edge length ``h``.

    A chain is a feature when it is at least ``min_quads * h`` long and ``min_edges`` edges,
    bends one way along ``min_sign_agreement`` of its length and its :attr:`SharpChains.roughness`
    is at most ``max_roughness``. A shorter chain that is as steady and joins features at all
    its ends (the short rim between two corners of a CAD part) is one too, so that the network of
    rims is constrained without gaps.
    """
    steady = (chains.sign_agreement >= min_sign_agreement) & (chains.roughness <= max_roughness)
    counts = np.bincount(chains.chain, minlength=len(chains))
    kept = steady & (chains.length >= min_quads * float(h)) & (counts >= min_edges)
    ends = chain_ends(chains, topo)
    for _ in range(3):  # a bridge may join another bridge
        touched = np.zeros(int(topo.edges.max()) + 1 if len(topo.edges) else 0, dtype=bool)
        touched[topo.edges[chains.edges[kept[chains.chain]]].ravel()] = True
        bridge = steady & ~kept & np.array([len(e) > 0 and bool(touched[e].all()) for e in ends], dtype=bool)
        if not bridge.any():
            break
        kept |= bridge
    return kept


@dataclass
class SharpChoice:
    """The sharp edges a field is constrained to, and why.

    Attributes
    ----------
    edges : (k,) int64
        The chosen edges (indices into ``topo.edges``).
    mode : str
        ``auto`` (the feature chains, the default), ``angle`` (every edge above ``angle``,
        ``--sharp-edges DEG``) or ``off`` (``--sharp-edges 0``).
    angle : float
    chains : SharpChains or None
        Every chain found (``auto`` only).
    kept : (c,) bool or None
        The chains kept (``auto`` only).
    h : float or None
        The quad edge length the chain lengths were measured against (``auto`` only).
    guides : (g,) int64
        Edges that constrain the field but are not held on quad edges: the creases of a
        faceted mesh (``auto`` only).
    faceted : float or None
        :func:`faceted_share` of the mesh (``auto`` only).
    released : int
        Guides let go where they would force a singularity no quad mesh has
        (:func:`release_forced_singularities`).
    """

    edges: np.ndarray
    mode: str
    angle: float
    chains: SharpChains | None = None
    kept: np.ndarray | None = None
    h: float | None = None
    guides: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    faceted: float | None = None
    released: int = 0

    @property
    def all_edges(self) -> np.ndarray:
        """The edges the field is constrained to: those held on quad edges and the guides."""
        return np.union1d(self.edges, self.guides).astype(np.int64)

    def summary(self) -> dict:
        """For the diagnostics: what was chosen, with the thresholds of the automatic choice."""
        out = {"mode": self.mode, "angle": float(self.angle), "edges": int(len(self.edges))}
        if self.mode == "auto":
            kept, chains, h = self.kept, self.chains, self.h
            assert kept is not None and chains is not None and h is not None  # the automatic choice sets them
            out.update(chains=int(kept.sum()), sharp_edges_found=int(len(chains.edges)),
                       chains_found=int(len(chains)), h=float(h), min_chain_quads=MIN_CHAIN_QUADS,
                       min_chain_edges=MIN_CHAIN_EDGES, max_roughness=MAX_ROUGHNESS,
                       chain_lengths_h=[round(float(x) / h, 2) for x in chains.length[kept]],
                       faceted_share=self.faceted, faceted_guides=int(len(self.guides)),
                       faceted_released=int(self.released), line=self.line())
        return out

    def line(self) -> str:
        """One line for the progress output and the report."""
        if self.mode == "off":
            return "sharp edges off (--sharp-edges 0)"
        if self.mode == "angle":
            return f"{len(self.edges)} sharp edges above {self.angle:g} degrees constrained (--sharp-edges)"
        kept, chains = self.kept, self.chains
        assert kept is not None and chains is not None  # mode "auto": the automatic choice sets them
        n, m = int(kept.sum()), int(len(self.edges))
        if self.released and not len(self.guides):
            return (f"faceted mesh ({self.faceted:.0%} of its bending on creases longer than a quad): its "
                    f"{self.released} creases are let go (they would pin a singularity no quad mesh has)"
                    + (f"; {n} sharp chains ({m} edges) constrained" if n else ""))
        if len(self.guides):
            held = f", {n} chains ({m} edges) of them held on quad edges" if n else ""
            freed = f" ({self.released} let go around vertices they would pin)" if self.released else ""
            return (f"faceted mesh ({self.faceted:.0%} of its bending on creases longer than a quad): "
                    f"{len(self.all_edges)} edges above {self.angle:g} degrees guide the field{held}{freed}; "
                    "--sharp-edges 0 turns it off")
        if n == 0:
            return (f"no sharp feature chains ({len(chains.edges)} edges above {self.angle:g} degrees, none "
                    "in a long steady chain); --sharp-edges DEG constrains every edge above DEG")
        return f"{n} sharp chains ({m} edges) constrained by default; --sharp-edges 0 turns it off"


def crowded_chains(V: np.ndarray, chains: SharpChains, kept: np.ndarray, h: float, topo: EdgeTopology,
                   close: float = CROWDED_QUADS, min_share: float = CROWDED_SHARE) -> np.ndarray:
    """(c,) bool: kept chains to let go because another kept chain runs within ``close * h`` of
    them along more than ``min_share`` of their length (away from the vertices where kept chains
    meet, within ``close * h`` of which every rim is close to its neighbours). Decided from the
    shortest chain up, each against the chains still held, so that of two parallel rims of a
    strip narrower than a quad the shorter goes and the other stays.

    The chains are sampled every ``h / 4`` along their edges and compared by nearest samples
    (one k-d tree per chain looked at: the chains are few)."""
    out = np.zeros(len(chains), dtype=bool)
    if kept.sum() < 2:
        return out
    sel = kept[chains.chain]
    ce, cc = chains.edges[sel], chains.chain[sel]
    a, b = V[topo.edges[ce, 0]], V[topo.edges[ce, 1]]
    n = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / (0.25 * h)).astype(np.int64), 1)
    owner = np.repeat(np.arange(len(ce)), n)
    t = (np.arange(len(owner)) - np.repeat(np.cumsum(n) - n, n) + 0.5) / n[owner]
    pts = a[owner] + t[:, None] * (b - a)[owner]
    lab = cc[owner]
    # vertices where two or more kept chains meet
    ends = np.zeros(len(V), dtype=np.int64)
    for c in np.unique(cc):
        np.add.at(ends, np.unique(topo.edges[ce[cc == c]].ravel()), 1)
    junction = V[ends >= 2]
    far = np.ones(len(pts), dtype=bool)
    if len(junction):
        d, _ = cKDTree(junction).query(pts)
        far = d >= close * h
    held = kept.copy()
    for c in np.argsort(chains.length, kind="stable"):
        if not held[c]:
            continue
        mine = (lab == c) & far
        other = held[lab] & (lab != c)
        if not mine.any() or not other.any():
            continue
        d, _ = cKDTree(pts[other]).query(pts[mine])
        if np.mean(d < close * h) > min_share:
            held[c] = False
            out[c] = True
    return out


def choose_sharp_edges(V: np.ndarray, F: np.ndarray, sharp_edges: float | None, h: float,
                       topo: EdgeTopology | None = None, faceted: bool = True) -> SharpChoice:
    """The sharp edges to constrain for the ``--sharp-edges`` setting: ``None`` (the default)
    the edges of the :func:`feature_chains` at the quad edge length ``h``, and on a faceted mesh
    (:func:`faceted_share` at least :data:`FACETED_SHARE`, and ``faceted``) every other edge above
    35 degrees as a guide; ``0`` none; ``DEG`` every interior edge whose |dihedral angle| exceeds
    DEG (the paper's rule). ``faceted=False`` (the image priors: their guidance decides the
    directions) gives a faceted mesh no guides."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    topo = topo if topo is not None else edge_topology(F, len(V))
    if sharp_edges is not None and float(sharp_edges) == 0:
        return SharpChoice(np.zeros(0, np.int64), "off", 0.0)
    if sharp_edges is not None:
        return SharpChoice(edges_above(V, F, float(sharp_edges), topo), "angle", float(sharp_edges))
    ang = dihedral_angles(V, F, topo)  # once for both
    chains = sharp_chains(V, F, SHARP_ANGLE, topo=topo, ang=ang)
    kept = feature_chains(chains, h, topo)
    kept &= ~crowded_chains(V, chains, kept, h, topo)
    held = chains.edges[kept[chains.chain]]
    share = faceted_share(V, F, h, SHARP_ANGLE, topo, ang=ang)
    guides = np.setdiff1d(chains.edges, held) if faceted and share >= FACETED_SHARE else np.zeros(0, np.int64)
    return SharpChoice(held, "auto", SHARP_ANGLE, chains, kept, float(h), guides.astype(np.int64), share)


def faceted_share(V: np.ndarray, F: np.ndarray, h: float, angle_deg: float = SHARP_ANGLE,
                  topo: EdgeTopology | None = None, min_quads: float = FACET_EDGE_QUADS,
                  ang: np.ndarray | None = None) -> float:
    """The share of a mesh's bending (length times |dihedral angle|, summed over the interior
    edges) on edges sharper than ``angle_deg`` and at least ``min_quads * h`` long: near 1 for a
    low-poly mesh whose facets are larger than the quads, near 0 for a fine mesh of a smooth
    shape (its sharp edges, if any, are shorter than a quad), and 0 for a flat one (``ang``: the
    dihedral angles of ``topo.edges`` when already computed)."""
    V = np.asarray(V, dtype=np.float64)
    topo = topo if topo is not None else edge_topology(np.asarray(F, dtype=np.int64), len(V))
    ang = np.abs(dihedral_angles(V, F, topo) if ang is None else ang)
    length = np.linalg.norm(V[topo.edges[:, 1]] - V[topo.edges[:, 0]], axis=1)
    bend = np.where(topo.interior, length * ang, 0.0)
    total = float(bend.sum())
    if not total > 0:
        return 0.0
    crease = (ang > np.deg2rad(angle_deg)) & (length >= min_quads * float(h))
    return float(bend[crease].sum() / total)


def release_forced_singularities(choice: SharpChoice, V: np.ndarray, F: np.ndarray, solver: PowerFieldSolver,
                                 others: np.ndarray | None = None, n: int = 4,
                                 rounds: int = RELEASE_ROUNDS) -> SharpChoice:
    """``choice`` with the guides let go that force a singularity no quad mesh has.

    A ring of faces pinned to creases fixes how far the field turns around what it encloses: the
    fan of a low-poly cap pinned to its rim, or the faces along the meridians around a pole, turn
    the cross by a whole turn around one vertex (index +1: a quad vertex of valence 0), which the
    map then tears at (a low-poly capsule gave no quads, an 8-sided cone 94 quads with holes).
    Here the smoothest field under the hard constraints of the guides, ``choice.edges`` and
    ``others`` (edge indices: the artist's, feature lines) is solved (``solver``, a
    :class:`crosslift.field.power_field.PowerFieldSolver`), and the guides with an end within
    ``r`` rings of a vertex whose index is above 1/n or below -2/n (for quads: a vertex of valence
    2 or less, or 7 or more) are let go (``r`` = 1, 2, ... over the rounds). If after ``rounds``
    rounds such a vertex is left, no guide is kept. The edges held on quad edges are not touched.
    Returns ``choice`` itself (``guides`` and ``released`` set).
    """
    guides = np.asarray(choice.guides, dtype=np.int64)
    if len(guides) == 0:
        return choice
    topo = solver.topo
    fixed = [np.asarray(choice.edges, np.int64)] + ([np.asarray(others, np.int64)] if others is not None else [])
    adj = sp.coo_matrix((np.ones(2 * len(topo.edges)), (topo.edges.ravel(), topo.edges[:, ::-1].ravel())),
                        shape=(len(V), len(V))).tocsr()
    start = len(guides)
    for r in range(1, rounds + 2):
        hf, hv, _ = edge_constraints(V, F, np.concatenate(fixed + [guides]), n, topo=topo)
        res = solver.solve(hard_faces=hf, hard_values=hv)
        idx = vertex_indices(V, F, res.field, n, geometry=solver.index_geometry)
        # the valence n (1 - index) of a quad vertex there: 3 to 6 (index +1/4 to -1/2) are quad
        # vertices; 2 or less (a whole turn: 0) and 7 or more are not usable ones
        bad = (idx > 1.0 / n + 1e-6) | (idx < -2.0 / n - 1e-6)
        if not bad.any():
            break
        if r > rounds:
            guides = guides[:0]
            break
        near = bad.astype(np.float64)
        for _ in range(r):
            near = near + adj @ near
        guides = guides[~(near[topo.edges[guides]] > 0).any(axis=1)]
        if len(guides) == 0:
            break
    choice.guides = guides
    choice.released = int(start - len(guides))
    return choice
