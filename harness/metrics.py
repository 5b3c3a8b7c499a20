"""Per-frame quality metrics of smeared meshes, and the long-form tables that hold them.

Geometry (pure functions over arrays, ``V`` (n,3) float64, ``F`` (m,3) int64):

* :func:`self_intersections` counts intersecting triangle pairs with libigl's CGAL
  binding (exact predicates); :func:`self_intersections_bruteforce` is an independent
  float64 separating-axis reference for small meshes. Both leave out every pair of
  triangles that share a vertex, where "share" means the same position: vertices with
  bit-identical coordinates (the split seam vertices of glTF meshes) are welded first.
* :func:`volume`, :func:`area`, :func:`is_closed`, :func:`euler_characteristic`,
  :func:`edge_stretch`, :func:`displacement`, :func:`temporal_jitter`,
  :func:`hausdorff_one_sided`, :func:`hausdorff`.
* :func:`frame_metrics` (input frame vs. smeared frame) and :func:`baseline_metrics`
  (a swept-volume baseline vs. the smeared frame) gather them into ``{name: float}``.
* :func:`multiples_metrics` (ghost copies drawn, their opacity) and :func:`lines_metrics`
  (motion lines drawn, their total length, :func:`polyline_lengths`) describe one frame of
  the other smear effects (:mod:`smear.effects`).

Effect metrics of the batch tables (``smear run``; only in jobs whose style draws the
effect; per output frame unless noted):

* ``copies_drawn``: ghost copies with a nonzero opacity at any vertex (of ``copies``);
  ``ghost_opacity_mean`` / ``ghost_opacity_max``: mean and largest opacity over all the
  frame's ghost vertices (``copies`` x n, transparent ones included).
* ``line_count``: motion lines drawn in the frame; ``line_length_total``: the sum of their
  lengths (segments within each line, scene units).
* ``multiples_coverage`` / ``lines_coverage`` (``[metrics] effect_coverage = true``): the
  fraction of the image each effect covers, before occlusion by the subject, from a
  coverage-only pass (:mod:`harness.render.coverage`); ``still_multiples_coverage`` /
  ``still_lines_coverage``: the same, measured in the ``[render]`` stills, at their frames.
* Timings (frame -1 rows, seconds): ``time_multiples`` / ``time_lines`` (computing each
  effect for the whole clip), ``time_effect_coverage`` (the coverage pass, set-up
  included) with ``time_coverage_multiples`` / ``time_coverage_lines`` (drawing each
  effect in it, all frames), ``time_render_multiples`` / ``time_render_lines`` (drawing
  each effect in the stills).

Tables: :func:`long_table` turns records ``{input, clip, style, params_hash, frame, ...,
metrics: {name: value}}`` into one row per (identity, metric); :func:`summary_table`
aggregates over frames; :func:`save_table` / :func:`read_table` write and read Parquet and
CSV; :func:`plot_metrics` draws one PNG per metric.

Example
-------
>>> rec = {"input": "builtin:capsule", "clip": "", "style": "identity",
...        "params_hash": "0f3a", "frame": 3, "metrics": frame_metrics(X[3], S[3], F)}
>>> df = long_table([rec])
>>> save_table(df, out_dir / "metrics")  # metrics.parquet, metrics.csv
"""

from __future__ import annotations

import logging
import os
import re
import tempfile
import time
from collections.abc import Iterable, Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

import igl
import igl.copyleft.cgal
import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from harness.native import captured_native_output

__all__ = [
    "COVERAGE_METRICS",
    "IDENTITY_COLUMNS",
    "LINES_METRICS",
    "MULTIPLES_METRICS",
    "area",
    "baseline_metrics",
    "displacement",
    "edge_stretch",
    "euler_characteristic",
    "frame_metrics",
    "hausdorff",
    "hausdorff_one_sided",
    "is_closed",
    "lines_metrics",
    "long_table",
    "multiples_metrics",
    "plot_metrics",
    "polyline_lengths",
    "read_table",
    "save_table",
    "self_intersecting_pairs",
    "self_intersecting_pairs_bruteforce",
    "self_intersections",
    "self_intersections_bruteforce",
    "summary_table",
    "temporal_jitter",
    "volume",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Identity columns every record of :func:`long_table` must have, in table order.
IDENTITY_COLUMNS = ("input", "clip", "style", "params_hash", "frame")
_STRING_COLUMNS = ("input", "clip", "style", "params_hash", "metric")
_SUMMARY_KEYS = ("input", "clip", "style", "params_hash", "metric")
_FLOAT_COLUMNS = ("value", "mean", "min", "max", "std")

# Brute force: relative bound on float64 rounding; a predicate within it of 0 is decided
# again in exact arithmetic.
_SAT_RTOL = 1e-12
# Brute force: face rows per AABB block and triangle pairs per separating-axis chunk,
# which bound its temporary memory (about 25 MB and 150 MB).
_AABB_BLOCK = 256
_SAT_CHUNK = 1 << 14


# --------------------------------------------------------------------------------------
# Input checks and small helpers
# --------------------------------------------------------------------------------------


def _check_vertices(V: ArrayLike, name: str = "V") -> FloatArray:
    out = np.ascontiguousarray(V, dtype=np.float64)
    if out.ndim != 2 or out.shape[1] != 3:
        raise ValueError(f"{name} must be (n,3), got shape {out.shape}")
    if not np.isfinite(out).all():
        raise ValueError(f"{name} holds non-finite coordinates")
    return out


def _check_mesh(V: ArrayLike, F: ArrayLike, name: str = "") -> tuple[FloatArray, IntArray]:
    Vc = _check_vertices(V, f"V{name}")
    Fa = np.asarray(F)
    if Fa.size == 0:
        Fa = Fa.reshape(0, 3)
    if Fa.ndim != 2 or Fa.shape[1] != 3:
        raise ValueError(f"F{name} must be (m,3), got shape {Fa.shape}")
    if Fa.size and not np.issubdtype(Fa.dtype, np.integer):
        raise ValueError(f"F{name} must hold integers, got {Fa.dtype}")
    Fc = np.ascontiguousarray(Fa, dtype=np.int64)
    if Fc.size and (Fc.min() < 0 or Fc.max() >= len(Vc)):
        raise ValueError(f"F{name} indexes outside V{name} (n={len(Vc)})")
    return Vc, Fc


def _welded_faces(V: FloatArray, F: IntArray) -> IntArray:
    """``F`` re-indexed so that vertices with identical coordinates share one index.

    ``+ 0.0`` turns ``-0.0`` into ``0.0`` so that the byte-wise row comparison of
    ``np.unique`` agrees with numeric equality.
    """
    _, inverse = np.unique(V + 0.0, axis=0, return_inverse=True)
    return inverse.reshape(-1)[F]


def _share_vertex(Fa: IntArray, Fb: IntArray) -> NDArray[np.bool_]:
    """(k,) whether face rows ``Fa[i]`` and ``Fb[i]`` (k,3) have an index in common."""
    return np.asarray((Fa[:, :, None] == Fb[:, None, :]).any(axis=(1, 2)), dtype=bool)


def _unique_edges(F: IntArray) -> IntArray:
    """(e,2) unique undirected edges ``i < j`` of the triangles ``F``, sorted."""
    E = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    if len(E) == 0:
        return E
    base = np.int64(E.max()) + 1
    keys = np.unique(E[:, 0] * base + E[:, 1])
    return np.stack([keys // base, keys % base], axis=1)


def _ratio(num: float, den: float) -> float:
    """``num / den``, NaN when ``den`` is 0."""
    return float(num / den) if den != 0 else float("nan")


#: ``volume_ratio`` is NaN when ``|volume_input| <= FLAT_VOLUME_RTOL * d^3`` (a flat frame),
#: ``d`` the diagonal of the input frame's bounding box.
FLAT_VOLUME_RTOL = 1e-9
#: ``area_ratio`` is NaN when ``area_input <= ZERO_AREA_RTOL * d^2`` (every triangle
#: degenerate).
ZERO_AREA_RTOL = 1e-12


def is_closed(V: ArrayLike, F: ArrayLike) -> bool:
    """Whether a triangle mesh is closed and consistently oriented.

    After welding vertices with identical coordinates (glTF seams), every directed edge
    ``i -> j`` of the triangles must be matched by as many ``j -> i``: no boundary, and
    neighbouring triangles agree on their orientation, so the divergence-theorem volume is
    the enclosed volume. Edges of degenerate triangles joining a vertex to itself are
    ignored; a mesh without faces is not closed.

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Returns
    -------
    bool
    """
    V, F = _check_mesh(V, F)
    if len(F) == 0:
        return False
    W = _welded_faces(V, F)
    E = W[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    E = E[E[:, 0] != E[:, 1]]
    if len(E) == 0:
        return False
    base = np.int64(E.max()) + 1
    forward = np.sort(E[:, 0] * base + E[:, 1])
    backward = np.sort(E[:, 1] * base + E[:, 0])
    return bool(np.array_equal(forward, backward))


def _diagonal(V: FloatArray, F: IntArray) -> float:
    """Bounding-box diagonal of the vertices referenced by ``F`` (0 without faces)."""
    if len(F) == 0:
        return 0.0
    P = V[np.unique(F)]
    return float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))


# --------------------------------------------------------------------------------------
# Self-intersections
# --------------------------------------------------------------------------------------


def self_intersecting_pairs(V: ArrayLike, F: ArrayLike) -> IntArray:
    """Intersecting pairs of triangles that share no vertex, by CGAL's exact predicates.

    Calls ``igl.copyleft.cgal.remesh_self_intersections(V, F, detect_only=True)``, whose
    third output ``IF`` lists every pair of faces whose closed triangles intersect
    (touching counts). libigl already treats pairs with one or two vertices in common
    (by index *or* by identical coordinates) specially: it reports them only where they
    intersect beyond the shared vertex or edge (a fold through a neighbour). This
    function drops those too, so that what remains are pairs with no common vertex
    position: ``F`` is welded (bit-identical coordinates share one index, as CGAL's
    geometric test does) and every pair whose welded rows have an index in common is
    removed, vectorised over ``IF``.

    Degenerate (zero-area) triangles, including those with a repeated index, never
    appear: libigl leaves exactly degenerate triangles out of its box tree, so a
    collapsed sliver piercing the surface is not counted.

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Returns
    -------
    (k,2) int64 array
        Face index pairs ``i < j``, sorted lexicographically, without duplicates.

    Notes
    -----
    libigl runs the triangle tests on ``std::thread::hardware_concurrency()`` threads
    (``LIBIGL_NUM_THREADS`` lowers that).
    """
    V, F = _check_mesh(V, F)
    if len(F) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    t0 = time.perf_counter()
    with captured_native_output("libigl remesh_self_intersections") as printed:
        try:
            IF = igl.copyleft.cgal.remesh_self_intersections(V, F, detect_only=True)[2]
        except RuntimeError as err:
            said = f"; it printed: {printed.summary()}" if printed.text else ""
            raise ValueError(f"libigl/CGAL self-intersection test failed ({err}{said})") from None
    t1 = time.perf_counter()
    IF = np.asarray(IF, dtype=np.int64).reshape(-1, 2)
    pairs = _finish_pairs(IF, _welded_faces(V, F))
    log.debug(
        "self-intersections: %d faces, %d CGAL pairs, %d without shared vertex "
        "(CGAL %.3f s, filter %.3f s)",
        len(F),
        len(IF),
        len(pairs),
        t1 - t0,
        time.perf_counter() - t1,
    )
    return pairs


def _finish_pairs(pairs: IntArray, W: IntArray) -> IntArray:
    """Sort each pair, drop duplicates and pairs whose welded faces ``W`` share a vertex."""
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    m = np.int64(len(W))
    keys = np.unique(pairs[:, 0] * m + pairs[:, 1])
    pairs = np.stack([keys // m, keys % m], axis=1)
    return pairs[~_share_vertex(W[pairs[:, 0]], W[pairs[:, 1]])]


def self_intersections(V: ArrayLike, F: ArrayLike) -> int:
    """Number of intersecting triangle pairs that share no vertex (CGAL, exact).

    See :func:`self_intersecting_pairs` for what is counted: closed triangles (touching
    counts), pairs sharing a vertex index or a vertex position excluded, degenerate
    triangles ignored.

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Returns
    -------
    int
        0 for an embedded (clean) mesh.
    """
    return len(self_intersecting_pairs(V, F))


def self_intersecting_pairs_bruteforce(V: ArrayLike, F: ArrayLike) -> IntArray:
    """Reference for :func:`self_intersecting_pairs`: all pairs, exact, for small meshes.

    Independent of CGAL. Candidate pairs are those whose closed axis-aligned boxes overlap
    (numpy broadcasting in blocks of face rows, O(m^2) comparisons); pairs whose welded
    faces share a vertex are removed as in :func:`self_intersecting_pairs`; the rest go
    through a separating-axis test vectorised over pairs. Two closed triangles are
    disjoint iff one of 17 axes strictly separates their projections: both normals, the 9
    cross products of an edge of one with an edge of the other, and the 6 in-plane edge
    normals ``n_A x e`` (which decide the coplanar case).

    The test runs in float64 first, relative to a vertex of each pair. A pair is settled
    there when one axis separates it, or every axis overlaps it, by more than a bound on
    the rounding error of that gap (first-order error propagation from the pair's extent
    and edge lengths, with a safety factor of some hundreds). The few others (touching
    parts, T-junctions, parallel edges: about 1000 of 55000 candidates on a 7k-triangle
    character frame) are decided again in exact integer arithmetic (every float64 is an
    integer multiple of a common power of two; numpy object arrays of Python ints).
    Degenerate triangles are decided the same way: a triangle is skipped iff its vertices
    are exactly collinear, as in CGAL. The result is therefore exact, like CGAL's.

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array, intended for m up to a few thousand (time and memory grow
        as m^2)

    Returns
    -------
    (k,2) int64 array
        Face index pairs ``i < j``, sorted lexicographically.
    """
    V, F = _check_mesh(V, F)
    W = _welded_faces(V, F)
    T = V[F]
    distinct = (W[:, 0] != W[:, 1]) & (W[:, 1] != W[:, 2]) & (W[:, 2] != W[:, 0])
    keep = np.flatnonzero(distinct & ~_degenerate(T))
    lo, hi = T[keep].min(axis=1), T[keep].max(axis=1)
    found: list[IntArray] = [np.zeros((0, 2), dtype=np.int64)]
    k = len(keep)
    for start in range(0, k, _AABB_BLOCK):
        stop = min(start + _AABB_BLOCK, k)
        overlap = np.all(lo[start:stop, None, :] <= hi[None, start:, :], axis=2)
        overlap &= np.all(lo[None, start:, :] <= hi[start:stop, None, :], axis=2)
        i, j = np.nonzero(overlap)
        i, j = i + start, j + start
        upper = j > i
        found.append(np.stack([keep[i[upper]], keep[j[upper]]], axis=1))
    cand = np.concatenate(found)
    cand = cand[~_share_vertex(W[cand[:, 0]], W[cand[:, 1]])]
    hit = np.zeros(len(cand), dtype=bool)
    undecided = np.zeros(len(cand), dtype=bool)
    for start in range(0, len(cand), _SAT_CHUNK):
        c = cand[start : start + _SAT_CHUNK]
        sure, hit[start : start + len(c)] = _triangles_intersect_float(T[c[:, 0]], T[c[:, 1]])
        undecided[start : start + len(c)] = ~sure
    if undecided.any():
        c = cand[undecided]
        hit[undecided] = _triangles_intersect_exact(T[c[:, 0]], T[c[:, 1]])
    log.debug(
        "brute force: %d faces, %d candidate pairs, %d decided exactly, %d intersecting",
        len(F),
        len(cand),
        int(undecided.sum()),
        int(hit.sum()),
    )
    return _finish_pairs(cand[hit], W)


def self_intersections_bruteforce(V: ArrayLike, F: ArrayLike) -> int:
    """Count of :func:`self_intersecting_pairs_bruteforce`, the reference for
    :func:`self_intersections` on small meshes (m up to a few thousand triangles).

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Returns
    -------
    int
    """
    return len(self_intersecting_pairs_bruteforce(V, F))


def _exact_integers(X: FloatArray) -> NDArray[np.object_]:
    """``X`` times a common power of two, as an object array of Python ints (exact)."""
    fracs = [Fraction(x) for x in X.reshape(-1).tolist()]
    den = max((f.denominator for f in fracs), default=1)
    ints = np.empty(len(fracs), dtype=object)
    ints[:] = [f.numerator * (den // f.denominator) for f in fracs]
    return ints.reshape(X.shape)


def _degenerate(T: FloatArray) -> NDArray[np.bool_]:
    """(m,) whether triangles ``T`` (m,3,3) have exactly collinear vertices."""
    e1, e2 = T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
    n = np.linalg.norm(np.cross(e1, e2), axis=1)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    out: NDArray[np.bool_] = n == 0
    unsure = n <= _SAT_RTOL * scale
    if unsure.any():
        X = _exact_integers(T[unsure])
        nx = np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
        out[unsure] = (nx == 0).all(axis=1)
    return out


def _sat_axes(eA: NDArray[Any], eB: NDArray[Any]) -> NDArray[Any]:
    """The 17 candidate separating axes (k,17,3) of triangles with edges ``eA``, ``eB``."""
    nA = np.cross(eA[:, 0], eA[:, 1])
    nB = np.cross(eB[:, 0], eB[:, 1])
    return np.concatenate(
        [
            nA[:, None, :],
            nB[:, None, :],
            np.cross(eA[:, :, None, :], eB[:, None, :, :]).reshape(-1, 9, 3),
            np.cross(nA[:, None, :], eA),
            np.cross(nA[:, None, :], eB),
        ],
        axis=1,
    )


def _sat_gaps(A: NDArray[Any], B: NDArray[Any], eA: NDArray[Any], eB: NDArray[Any]) -> Any:
    """(k,17) gap between the projections of ``A`` and ``B`` on each axis (> 0: apart)."""
    axes = _sat_axes(eA, eB)
    pA = (axes[:, :, None, :] * A[:, None, :, :]).sum(axis=3)
    pB = (axes[:, :, None, :] * B[:, None, :, :]).sum(axis=3)
    return np.maximum(pB.min(axis=2) - pA.max(axis=2), pA.min(axis=2) - pB.max(axis=2))


def _triangles_intersect_float(
    A: FloatArray, B: FloatArray
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Float64 separating-axis test of closed triangles ``A[i]``, ``B[i]``, each (k,3,3).

    Returns ``(decided, intersect)``, two (k,) bool arrays; ``intersect`` is meaningful
    where ``decided``: every axis' gap exceeds the rounding bound in magnitude, or one
    axis separates by more than it.
    """
    origin = A[:, :1, :]
    A = A - origin
    B = B - origin
    eA = np.roll(A, -1, axis=1) - A  # edge c runs from vertex c to c + 1
    eB = np.roll(B, -1, axis=1) - B
    gap = _sat_gaps(A, B, eA, eB)
    # Rounding bound of each gap. Coordinates relative to the origin are within D of 0 and
    # off by at most eps D, so every edge is off by about 2 eps D; an axis that is a
    # product of edges of lengths L_i is then off by about eps D sum_i prod_{j != i} L_j,
    # which moves a projection by D times that, plus eps D prod_i L_i for the dot product.
    # _SAT_RTOL is some 4500 eps, far above the constants left out.
    lA, lB = np.linalg.norm(eA, axis=2), np.linalg.norm(eB, axis=2)
    pA, pB = lA[:, 0] * lA[:, 1], lB[:, 0] * lB[:, 1]  # |n_A|, |n_B| bounds
    sA, sB = lA[:, 0] + lA[:, 1], lB[:, 0] + lB[:, 1]
    prod = np.concatenate(
        [
            pA[:, None],
            pB[:, None],
            (lA[:, :, None] * lB[:, None, :]).reshape(-1, 9),
            pA[:, None] * lA,
            pA[:, None] * lB,
        ],
        axis=1,
    )
    first_order = np.concatenate(
        [
            sA[:, None],
            sB[:, None],
            (lA[:, :, None] + lB[:, None, :]).reshape(-1, 9),
            pA[:, None] + sA[:, None] * lA,
            pA[:, None] + sA[:, None] * lB,
        ],
        axis=1,
    )
    D = np.maximum(np.linalg.norm(A, axis=2).max(axis=1), np.linalg.norm(B, axis=2).max(axis=1))
    D = D[:, None]
    margin = _SAT_RTOL * D * (D * first_order + prod)
    apart = (gap > margin).any(axis=1)
    overlap = (gap < -margin).all(axis=1)
    return apart | overlap, overlap


def _triangles_intersect_exact(A: FloatArray, B: FloatArray) -> NDArray[np.bool_]:
    """Exact separating-axis test (Python integers) of triangles ``A[i]``, ``B[i]``."""
    X = _exact_integers(np.concatenate([A, B], axis=1))
    A_, B_ = X[:, :3], X[:, 3:]
    eA = np.roll(A_, -1, axis=1) - A_
    eB = np.roll(B_, -1, axis=1) - B_
    gap = _sat_gaps(A_, B_, eA, eB)
    return np.asarray(~(gap > 0).any(axis=1), dtype=bool)


# --------------------------------------------------------------------------------------
# Global shape measures
# --------------------------------------------------------------------------------------


def volume(V: ArrayLike, F: ArrayLike) -> float:
    """Signed volume enclosed by a triangle mesh (divergence theorem).

    ``sum_f (v0 - c) . ((v1 - c) x (v2 - c)) / 6`` with ``c`` the mean of the vertices
    referenced by ``F``; positive for a closed mesh with outward (counter-clockwise seen
    from outside) triangles. For a closed mesh ``c`` does not change the value (it only
    reduces rounding); for an open mesh the value is that of the cone from ``c``, which
    does not change under rigid motions.

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Returns
    -------
    float
        Volume in cubed units of ``V``; 0 for no faces.
    """
    V, F = _check_mesh(V, F)
    if len(F) == 0:
        return 0.0
    c = V[np.unique(F)].mean(axis=0)
    T = V[F] - c
    return float(np.einsum("fd,fd->", T[:, 0], np.cross(T[:, 1], T[:, 2])) / 6.0)


def area(V: ArrayLike, F: ArrayLike) -> float:
    """Total surface area ``sum_f |(v1 - v0) x (v2 - v0)| / 2``.

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Returns
    -------
    float
        Area in squared units of ``V``.
    """
    V, F = _check_mesh(V, F)
    T = V[F]
    return float(np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1).sum() / 2)


def euler_characteristic(V: ArrayLike, F: ArrayLike) -> int:
    """Euler characteristic ``chi = V - E + F`` of the triangle mesh.

    Counts only vertices referenced by ``F`` and unique undirected edges (by index: split
    seam vertices are distinct vertices here). 2 for a sphere, 0 for a torus, ``2 - 2g``
    for a closed surface of genus ``g``, summed over connected components.

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Returns
    -------
    int
    """
    _, F = _check_mesh(V, F)
    return int(np.unique(F).size - len(_unique_edges(F)) + len(F))


def edge_stretch(V_ref: ArrayLike, V: ArrayLike, F: ArrayLike) -> dict[str, float]:
    """Length ratio of every unique edge, deformed over reference.

    Parameters
    ----------
    V_ref : (n,3) float64 array
        Reference (input) positions.
    V : (n,3) float64 array
        Deformed (smeared) positions, same vertex order.
    F : (m,3) int64 array

    Returns
    -------
    dict
        ``edge_stretch_max``, ``edge_stretch_mean``, ``edge_stretch_p95`` (95th percentile,
        linear interpolation) of ``|V_j - V_i| / |V_ref_j - V_ref_i|`` over the unique
        undirected edges ``(i,j)`` of ``F``; edges of zero reference length are ignored.
        NaN when no edge is left. A uniform scale by ``s`` gives ``s`` for all three.
    """
    V_ref, F = _check_mesh(V_ref, F)
    V = _check_vertices(V)
    if V.shape != V_ref.shape:
        raise ValueError(f"V {V.shape} and V_ref {V_ref.shape} differ in shape")
    E = _unique_edges(F)
    L_ref = np.linalg.norm(V_ref[E[:, 1]] - V_ref[E[:, 0]], axis=1)
    L = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    valid = L_ref > 0
    if not valid.any():
        nan = float("nan")
        return {"edge_stretch_max": nan, "edge_stretch_mean": nan, "edge_stretch_p95": nan}
    r = L[valid] / L_ref[valid]
    return {
        "edge_stretch_max": float(r.max()),
        "edge_stretch_mean": float(r.mean()),
        "edge_stretch_p95": float(np.percentile(r, 95)),
    }


def displacement(V_ref: ArrayLike, V: ArrayLike) -> dict[str, float]:
    """Distance each vertex moved from ``V_ref`` to ``V``.

    Parameters
    ----------
    V_ref, V : (n,3) float64 arrays, same vertex order

    Returns
    -------
    dict
        ``displacement_max`` and ``displacement_mean`` of ``|V_i - V_ref_i|`` over all
        vertices, in units of ``V`` (0 for no vertices).
    """
    V_ref = _check_vertices(V_ref, "V_ref")
    V = _check_vertices(V)
    if V.shape != V_ref.shape:
        raise ValueError(f"V {V.shape} and V_ref {V_ref.shape} differ in shape")
    if len(V) == 0:
        return {"displacement_max": 0.0, "displacement_mean": 0.0}
    d = np.linalg.norm(V - V_ref, axis=1)
    return {"displacement_max": float(d.max()), "displacement_mean": float(d.mean())}


def temporal_jitter(beta: ArrayLike) -> FloatArray:
    """Mean frame-to-frame change of the stylized weights ``beta``.

    Parameters
    ----------
    beta : (T,n) float64 array
        One row per frame (the ``beta`` of :mod:`smear.stylize`, Eq. (5)).

    Returns
    -------
    (T,) float64 array
        ``jitter[f] = mean_i |beta[f,i] - beta[f-1,i]|``, and ``jitter[0] = 0``.
    """
    b = np.asarray(beta, dtype=np.float64)
    if b.ndim != 2:
        raise ValueError(f"beta must be (T,n), got shape {b.shape}")
    out = np.zeros(len(b), dtype=np.float64)
    if b.shape[1] and len(b) > 1:
        out[1:] = np.abs(np.diff(b, axis=0)).mean(axis=1)
    return out


def hausdorff_one_sided(VA: ArrayLike, FA: ArrayLike, VB: ArrayLike, FB: ArrayLike) -> float:
    """Largest distance from a vertex of mesh A to the surface of mesh B.

    ``max_{a in vertices(FA)} min_{b in B} |a - b|`` with exact point-triangle distances
    (``igl.point_mesh_squared_distance``). Sampling A at its vertices only, it is a lower
    bound of the one-sided Hausdorff distance (the true maximum may fall inside a face).

    Parameters
    ----------
    VA : (nA,3) float64 array
    FA : (mA,3) int64 array; only the vertices it references are used
    VB : (nB,3) float64 array
    FB : (mB,3) int64 array, at least one face

    Returns
    -------
    float
        In units of ``V``; 0 when ``FA`` is empty.
    """
    VA, FA = _check_mesh(VA, FA, "A")
    VB, FB = _check_mesh(VB, FB, "B")
    if len(FA) == 0:
        return 0.0
    if len(FB) == 0:
        raise ValueError("mesh B has no faces")
    P = np.ascontiguousarray(VA[np.unique(FA)])
    with captured_native_output("libigl point_mesh_squared_distance"):
        sqrD = igl.point_mesh_squared_distance(P, VB, FB)[0]
    return float(np.sqrt(np.max(sqrD)))


def hausdorff(VA: ArrayLike, FA: ArrayLike, VB: ArrayLike, FB: ArrayLike) -> float:
    """Symmetric (vertex-sampled) Hausdorff distance: the larger of both one-sided ones.

    Parameters
    ----------
    VA, FA, VB, FB
        As in :func:`hausdorff_one_sided`.

    Returns
    -------
    float
    """
    return max(hausdorff_one_sided(VA, FA, VB, FB), hausdorff_one_sided(VB, FB, VA, FA))


# --------------------------------------------------------------------------------------
# Per-frame bundles
# --------------------------------------------------------------------------------------


def frame_metrics(
    V_in: ArrayLike,
    V_out: ArrayLike,
    F: ArrayLike,
    *,
    beta: ArrayLike | None = None,
    beta_prev: ArrayLike | None = None,
    intersections: bool = True,
) -> dict[str, float]:
    """Every per-frame metric of a smeared frame against its input frame.

    Parameters
    ----------
    V_in : (n,3) float64 array
        Input (unsmeared) positions of the frame.
    V_out : (n,3) float64 array
        Smeared positions (Eq. (6)), same vertex order.
    F : (m,3) int64 array
        Shared triangles.
    beta : (n,) float64 array, optional
        Stylized weights of this frame.
    beta_prev : (n,) float64 array, optional
        Stylized weights of the previous frame.
    intersections : bool, default True
        Count self-intersections (the slowest metric). When False their three keys are
        present with NaN values, so every call returns the same keys.

    Returns
    -------
    dict
        ``self_intersections_input``, ``self_intersections_output``,
        ``self_intersections_added`` (output minus input, may be negative),
        ``volume_input``, ``volume_output`` (:func:`volume`: the enclosed volume of a closed
        mesh, the cone volume from the centroid for an open one), ``volume_ratio``,
        ``input_closed``, ``area_input``, ``area_output``, ``area_ratio``,
        ``edge_stretch_max``, ``edge_stretch_mean``, ``edge_stretch_p95``,
        ``displacement_max``, ``displacement_mean``, ``euler_input``, ``euler_output``
        (equal by construction: the faces are shared), ``euler_preserved`` (1.0 / 0.0),
        ``jitter`` (``mean |beta - beta_prev|``; 0 when either is None). All floats.

    Notes
    -----
    Degenerate meshes. The ratios are defined only where their denominator is:

    * ``input_closed`` is 1.0 when the input frame is closed and consistently oriented
      (:func:`is_closed`, after welding identical positions), else 0.0.
    * ``volume_ratio = volume_output / volume_input`` when ``input_closed`` is 1 and the
      input is not flat (``|volume_input| > FLAT_VOLUME_RTOL * d^3``, ``d`` its
      bounding-box diagonal); otherwise NaN, "not defined": an open mesh encloses no
      volume (its cone volume is close to 0 for a sheet and the ratio meaningless, such
      as 1e13), and a flat frame has zero volume. The reason is in the same record:
      ``input_closed == 0`` (open) or ``volume_input`` about 0 (flat).
    * ``area_ratio = area_output / area_input``, NaN when every input triangle is
      degenerate (``area_input <= ZERO_AREA_RTOL * d^2``).

    NaN is written as an empty cell in CSV, as null in Parquet and JSON, and is skipped by
    :func:`summary_table`.
    """
    V_in, F = _check_mesh(V_in, F)
    V_out = _check_vertices(V_out, "V_out")
    if V_out.shape != V_in.shape:
        raise ValueError(f"V_out {V_out.shape} and V_in {V_in.shape} differ in shape")
    out: dict[str, float] = {}
    if intersections:
        si_in, si_out = self_intersections(V_in, F), self_intersections(V_out, F)
        out["self_intersections_input"] = float(si_in)
        out["self_intersections_output"] = float(si_out)
        out["self_intersections_added"] = float(si_out - si_in)
    else:
        for key in ("input", "output", "added"):
            out[f"self_intersections_{key}"] = float("nan")
    vol_in, vol_out = volume(V_in, F), volume(V_out, F)
    area_in, area_out = area(V_in, F), area(V_out, F)
    closed = is_closed(V_in, F)
    d = _diagonal(V_in, F)
    nan = float("nan")
    solid = closed and abs(vol_in) > FLAT_VOLUME_RTOL * d**3
    out |= {
        "volume_input": vol_in,
        "volume_output": vol_out,
        "volume_ratio": _ratio(vol_out, vol_in) if solid else nan,
        "input_closed": 1.0 if closed else 0.0,
        "area_input": area_in,
        "area_output": area_out,
        "area_ratio": _ratio(area_out, area_in) if area_in > ZERO_AREA_RTOL * d**2 else nan,
    }
    out |= edge_stretch(V_in, V_out, F)
    out |= displacement(V_in, V_out)
    chi_in, chi_out = euler_characteristic(V_in, F), euler_characteristic(V_out, F)
    out["euler_input"] = float(chi_in)
    out["euler_output"] = float(chi_out)
    out["euler_preserved"] = 1.0 if chi_in == chi_out else 0.0
    jitter = 0.0
    if beta is not None and beta_prev is not None:
        b = np.asarray(beta, dtype=np.float64).reshape(-1)
        bp = np.asarray(beta_prev, dtype=np.float64).reshape(-1)
        if b.shape != bp.shape:
            raise ValueError(f"beta {b.shape} and beta_prev {bp.shape} differ in shape")
        jitter = float(np.abs(b - bp).mean()) if b.size else 0.0
    out["jitter"] = jitter
    return out


def baseline_metrics(
    SV: ArrayLike, SF: ArrayLike, V_out: ArrayLike, F: ArrayLike
) -> dict[str, float]:
    """Compare a swept-volume baseline surface with the smeared frame.

    Parameters
    ----------
    SV : (p,3) float64 array
        Baseline (swept-volume) surface vertices.
    SF : (q,3) int64 array
        Baseline triangles.
    V_out : (n,3) float64 array
        Smeared positions.
    F : (m,3) int64 array
        Smeared mesh triangles.

    Returns
    -------
    dict
        ``faces`` (q), ``volume`` (of the baseline), ``hausdorff_to_smear`` (baseline
        vertices to the smeared surface) and ``hausdorff_from_smear`` (smeared vertices to
        the baseline surface), both from :func:`hausdorff_one_sided`.
    """
    SV, SF = _check_mesh(SV, SF, "S")
    V_out, F = _check_mesh(V_out, F, "_out")
    return {
        "faces": float(len(SF)),
        "volume": volume(SV, SF),
        "hausdorff_to_smear": hausdorff_one_sided(SV, SF, V_out, F),
        "hausdorff_from_smear": hausdorff_one_sided(V_out, F, SV, SF),
    }


# --------------------------------------------------------------------------------------
# The other smear effects (multiples and motion lines, :mod:`smear.effects`)
# --------------------------------------------------------------------------------------

#: Per-frame metric names of :func:`multiples_metrics` and :func:`lines_metrics`, and of
#: the image coverage measured when effects are drawn (``multiples_coverage``,
#: ``lines_coverage``: see :func:`harness.render.coverage.effect_coverage`).
MULTIPLES_METRICS = ("copies_drawn", "ghost_opacity_mean", "ghost_opacity_max")
LINES_METRICS = ("line_count", "line_length_total")
COVERAGE_METRICS = ("multiples_coverage", "lines_coverage")


def multiples_metrics(opacity: ArrayLike) -> dict[str, float]:
    """The ghost copies of one frame, from their per-vertex opacity.

    Parameters
    ----------
    opacity : (K,n) float array in [0, 1]
        Opacity of every vertex of each of the ``K`` ghost copies of the frame (a frame
        of ``multiples.npz``'s ``opacity``).

    Returns
    -------
    dict
        ``copies_drawn``: copies with a nonzero opacity at any vertex (a copy that is
        transparent everywhere draws nothing), in ``[0, K]``; ``ghost_opacity_mean``: mean
        opacity over all ``K n`` ghost vertices of the frame, transparent ones included
        (0 for a still input); ``ghost_opacity_max``: the largest. All 0 for no copies or
        no vertices.
    """
    op = np.asarray(opacity, dtype=np.float64)
    if op.ndim != 2:
        raise ValueError(f"opacity must be (K,n), got shape {op.shape}")
    if not np.isfinite(op).all():
        raise ValueError("opacity holds non-finite values")
    if op.size == 0:
        return dict.fromkeys(MULTIPLES_METRICS, 0.0)
    return {
        "copies_drawn": float((op > 0).any(axis=1).sum()),
        "ghost_opacity_mean": float(op.mean()),
        "ghost_opacity_max": float(op.max()),
    }


def polyline_lengths(points: ArrayLike, line_offsets: ArrayLike) -> FloatArray:
    """Length of each polyline: the sum of its segments' lengths.

    Parameters
    ----------
    points : (N,3) float array
    line_offsets : (L+1,) int array, non-decreasing
        Line ``l`` owns points ``line_offsets[l]:line_offsets[l+1]``; no segment joins the
        last point of a line to the first of the next.

    Returns
    -------
    (L,) float64 array
        0 for a line of fewer than two points.
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    off = np.asarray(line_offsets)
    if off.ndim != 1 or off.size == 0 or not np.issubdtype(off.dtype, np.integer):
        raise ValueError(f"line_offsets must be a nonempty 1-d integer array, got {off!r}")
    off = off.astype(np.int64)
    if (np.diff(off) < 0).any() or off[0] < 0 or off[-1] > len(P):
        raise ValueError(f"line_offsets must rise within [0, {len(P)}], got {off.tolist()}")
    if not np.isfinite(P).all():
        raise ValueError("points hold non-finite coordinates")
    L = off.size - 1
    out = np.zeros(L, dtype=np.float64)
    if L == 0 or off[-1] - off[0] < 2:
        return out
    Q = P[off[0] : off[-1]]
    owner = np.repeat(np.arange(L), np.diff(off))
    seg = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    inner = owner[1:] == owner[:-1]  # segments inside one line
    np.add.at(out, owner[1:][inner], seg[inner])
    return out


def lines_metrics(points: ArrayLike, line_offsets: ArrayLike) -> dict[str, float]:
    """The motion lines of one frame.

    Parameters
    ----------
    points : (N,3) float array
        The frame's line points (see :func:`harness.io.effects_npz.frame_lines`).
    line_offsets : (L+1,) int array
        The frame's lines, local to ``points``.

    Returns
    -------
    dict
        ``line_count``: lines ``L`` drawn in the frame (0 for a still input);
        ``line_length_total``: the sum over those lines of their segment lengths
        (:func:`polyline_lengths`), in scene units.
    """
    lengths = polyline_lengths(points, line_offsets)
    return {"line_count": float(lengths.size), "line_length_total": float(lengths.sum())}


# --------------------------------------------------------------------------------------
# Long-form tables
# --------------------------------------------------------------------------------------


def long_table(records: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """One row per (identity, metric) from per-frame records.

    Parameters
    ----------
    records : iterable of mappings
        Each has the identity keys ``input``, ``clip``, ``style``, ``params_hash``,
        ``frame``, a ``metrics`` mapping ``{name: value}``, and optionally more identity
        keys (kept as columns after ``frame``, in the order first seen; missing in a
        record gives NA).

    Returns
    -------
    pandas.DataFrame
        Columns ``input, clip, style, params_hash, frame, [extra...], metric, value`` in
        record order then metric order. ``input``, ``clip``, ``style``, ``params_hash``
        and ``metric`` are ``str`` (None becomes ``""``), ``frame`` int64, ``value``
        float64.

    Raises
    ------
    ValueError
        A record lacks an identity key or ``metrics``, has a non-integral frame, or has a
        ``metric`` or ``value`` key.
    """
    ident: dict[str, list[Any]] = {}
    extras: dict[str, None] = {}
    counts: list[int] = []
    names: list[str] = []
    values: list[float] = []
    recs = list(records)
    for rec in recs:
        for key in rec:
            if key != "metrics" and key not in IDENTITY_COLUMNS:
                extras.setdefault(key, None)
    clash = sorted({"metric", "value"} & set(extras))
    if clash:
        raise ValueError(f"records may not have the keys {', '.join(clash)} (table columns)")
    columns = (*IDENTITY_COLUMNS, *extras)
    for col in columns:
        ident[col] = []
    for n, rec in enumerate(recs):
        missing = [k for k in (*IDENTITY_COLUMNS, "metrics") if k not in rec]
        if missing:
            raise ValueError(f"record {n} lacks {', '.join(missing)}")
        metrics = rec["metrics"]
        for col in columns:
            ident[col].append(rec.get(col))
        counts.append(len(metrics))
        names.extend(str(k) for k in metrics)
        values.extend(float(v) for v in metrics.values())
    reps = np.asarray(counts, dtype=np.int64)
    data: dict[str, Any] = {}
    for col in columns:
        vals = ident[col]
        if col == "frame":
            frames = np.asarray([_as_frame(v, i) for i, v in enumerate(vals)], dtype=np.int64)
            data[col] = np.repeat(frames, reps)
        elif col in _STRING_COLUMNS:
            strs = np.asarray(["" if v is None else str(v) for v in vals], dtype=object)
            data[col] = pd.array(np.repeat(strs, reps), dtype="str")
        else:
            obj = np.empty(len(vals), dtype=object)
            obj[:] = vals
            data[col] = pd.Series(np.repeat(obj, reps)).infer_objects()
    data["metric"] = pd.array(names, dtype="str")
    data["value"] = np.asarray(values, dtype=np.float64)
    return pd.DataFrame(data)


def _as_frame(v: Any, n: int) -> int:
    try:
        f = int(v)
        ok = f == v
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"record {n}: frame must be an integer, got {v!r}")
    return f


def summary_table(df: pd.DataFrame) -> pd.DataFrame:
    """Statistics over frames of a :func:`long_table`.

    Parameters
    ----------
    df : pandas.DataFrame
        A long table (columns ``input, clip, style, params_hash, frame, metric, value``).

    Returns
    -------
    pandas.DataFrame
        One row per (``input``, ``clip``, ``style``, ``params_hash``, ``metric``), in order
        of first appearance, with ``mean``, ``min``, ``max``, ``std`` (population, ddof 0)
        of ``value`` (NaN values skipped) and ``count`` (non-NaN values, int64).
    """
    g = df.groupby(list(_SUMMARY_KEYS), sort=False, observed=True, dropna=False)["value"]
    out = pd.concat(
        {
            "mean": g.mean(),
            "min": g.min(),
            "max": g.max(),
            "std": g.std(ddof=0),
            "count": g.count().astype(np.int64),
        },
        axis=1,
    ).reset_index()
    for col in _FLOAT_COLUMNS[1:]:
        out[col] = out[col].astype(np.float64)
    return out


def save_table(df: pd.DataFrame, stem: str | os.PathLike[str]) -> list[Path]:
    """Write ``stem.parquet`` (pyarrow) and ``stem.csv``, each atomically.

    Each file is written under a temporary name in the same folder and renamed over the
    target, so a reader never sees a partial file. The folder is created if needed.

    Parameters
    ----------
    df : pandas.DataFrame
    stem : str or path-like
        Output path without suffix (``out/metrics`` gives ``out/metrics.parquet`` and
        ``out/metrics.csv``).

    Returns
    -------
    list of Path
        ``[stem.parquet, stem.csv]``.
    """
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for suffix in (".parquet", ".csv"):
        path = stem.parent / (stem.name + suffix)
        fd, tmp = tempfile.mkstemp(dir=stem.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        try:
            if suffix == ".parquet":
                df.to_parquet(tmp, engine="pyarrow", index=False)
            else:
                df.to_csv(tmp, index=False)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        paths.append(path)
    log.info("wrote %s (%d rows)", ", ".join(map(str, paths)), len(df))
    return paths


def read_table(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a table written by :func:`save_table`, from Parquet or CSV.

    CSV columns get the dtypes :func:`long_table` and :func:`summary_table` produce:
    identity and ``metric`` columns ``str`` (an empty field is ``""``), ``frame`` and
    ``count`` int64, ``value``/``mean``/``min``/``max``/``std`` float64 (an empty field is
    NaN); other columns are inferred.

    Parameters
    ----------
    path : str or path-like
        A ``.parquet`` or ``.csv`` file.

    Returns
    -------
    pandas.DataFrame
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".parquet":
        return pd.read_parquet(path, engine="pyarrow")
    if suffix != ".csv":
        raise ValueError(f"{path}: expected a .parquet or .csv file")
    header = pd.read_csv(path, nrows=0).columns
    dtype: dict[str, Any] = {}
    for col in header:
        if col in _STRING_COLUMNS:
            dtype[col] = "str"
        elif col in ("frame", "count"):
            dtype[col] = np.int64
        elif col in _FLOAT_COLUMNS:
            dtype[col] = np.float64
    na = {col: [""] for col in header if col in _FLOAT_COLUMNS}
    return pd.read_csv(path, dtype=dtype, keep_default_na=False, na_values=na)


def plot_metrics(
    df: pd.DataFrame,
    out_dir: str | os.PathLike[str],
    *,
    metrics: Sequence[str] | None = None,
) -> list[Path]:
    """One PNG per metric: value over frames, one line per style.

    Parameters
    ----------
    df : pandas.DataFrame
        A :func:`long_table`.
    out_dir : str or path-like
        Created if needed. Files are ``<metric>.png`` (characters other than letters,
        digits, ``.``, ``_``, ``-`` replaced by ``_``).
    metrics : sequence of str, optional
        Metrics to draw, in this order (default: all, in order of first appearance).

    Returns
    -------
    list of Path
        The PNG files, in metric order.

    Notes
    -----
    Lines are labelled by style; when the table holds several (input, clip, params_hash)
    series, labels add them. Uses matplotlib's Agg backend (set here) and closes every
    figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    present = list(dict.fromkeys(df["metric"]))
    names = present if metrics is None else list(metrics)
    unknown = sorted(set(names) - set(present))
    if unknown:
        raise ValueError(f"metrics not in the table: {', '.join(unknown)}")
    files = [out / (re.sub(r"[^A-Za-z0-9._-]", "_", name) + ".png") for name in names]
    if len(set(files)) != len(files):
        raise ValueError("two metric names map to the same file name")
    series = ["input", "clip"]
    inputs = list(dict.fromkeys(map(tuple, df[series].astype(str).to_numpy())))
    # one panel per input (and clip), one line per style; a style sweep's variants are
    # told apart by their params hash when they share a name
    hashes_per_style = df.groupby("style", observed=True)["params_hash"].nunique()
    for name, path in zip(names, files, strict=True):
        sub = df[df["metric"] == name]
        rows = len(inputs)
        fig, axes = plt.subplots(rows, 1, figsize=(6.4, 1.0 + 2.2 * rows), dpi=90, squeeze=False)
        fig.subplots_adjust(
            left=0.12, right=0.68, bottom=0.1 / rows, top=1 - 0.12 / rows, hspace=0.5
        )
        try:
            for ax, (inp, clip) in zip(axes[:, 0], inputs, strict=True):
                part = sub[(sub["input"].astype(str) == inp) & (sub["clip"].astype(str) == clip)]
                for (style, params_hash), g in part.groupby(
                    ["style", "params_hash"], sort=False, observed=True
                ):
                    label = str(style)
                    if hashes_per_style.get(style, 1) > 1:
                        label += f" ({params_hash})"
                    g = g.sort_values("frame", kind="stable")
                    ax.plot(g["frame"].to_numpy(), g["value"].to_numpy(), lw=1.2, label=label)
                ax.set_title(f"{name}: {inp}" + (f" / {clip}" if clip else ""), fontsize="small")
                ax.set_xlabel("frame", fontsize="small")
                ax.grid(alpha=0.3)
                ax.tick_params(labelsize="x-small")
                ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
            fig.savefig(path, metadata={"Software": None})
        finally:
            plt.close(fig)
    log.info("wrote %d metric plots to %s", len(files), out)
    return files
