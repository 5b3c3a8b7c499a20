"""Built-in procedural animations: the test scenes of Basset, Bénard, Barla 2023.

Each builder returns an :class:`~smear.animation.AnimatedMesh` whose ``source`` is
``"builtin:<name>"``, sampled at ``times = arange(T) / fps``:

``capsule_bend`` (:func:`capsule_bend_translate`)
    Fig. 3a: a two-bone capsule bending at its middle joint while translating left to right.
``capsule_translate`` (:func:`capsule_translate`)
    Fig. 4a: the same capsule held in a fixed bend, translating left to right; the upper bone
    is partly collinear with the motion.
``thrown`` (:func:`thrown_object`)
    Fig. 6a: a rigid spiky, dented, bumpy object (no skeleton) thrown along a parabola while
    spinning.
``cylinder`` (:func:`two_bone_cylinder`)
    The benchmark case: a dense closed two-bone cylinder bending and translating.

Two-bone layout (``capsule_*`` and ``cylinder``)
------------------------------------------------
The rest pose stands on the origin along ``+Y``, with total length ``L = 2`` (caps included)
and radius ``R = 0.25``. Joint 0 (``"lower"``) sits at the base ``(0, 0, 0)``, joint 1
(``"upper"``) at the middle ``(0, L/2, 0)``; the rest-pose (bind) joint matrices are pure
translations to those points (:func:`two_bone_rest_world`). Bone 0 runs from the base to the
middle, bone 1 from the middle to the top axis point ``(0, L, 0)``, which moves with bone 1.
The posed vertices are the linear blend skinning of the rest vertices,
``x_i(f) = sum_b w_ib world[f,b] rest_world[b]^-1 [r_i; 1]``, computed from the very
``Skeleton.world`` matrices stored in the result. Weights blend bone 0 into bone 1 by a
smoothstep of the height over a band ``|y - L/2| < R`` and are exactly 0 or 1 outside it.

Meshes are surfaces of revolution (or a radial displacement of one), built with vectorised
numpy: closed, edge-manifold, genus 0, outward oriented, without duplicate vertices.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from smear.animation import AnimatedMesh, Skeleton, SkinWeights

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Total length of the two-bone capsule and cylinder, caps included (scene units).
TWO_BONE_LENGTH = 2.0
#: Radius of the two-bone capsule and cylinder (scene units).
TWO_BONE_RADIUS = 0.25
#: Joint names of the two-bone skeleton (root first).
TWO_BONE_JOINTS = ("lower", "upper")

_TRAVEL = 4.0  # distance travelled along +X by the two-bone scenes (scene units)
_BEND_AMPLITUDE_DEG = 60.0  # peak bend of bone 1 in the bend scenes (degrees)


# --------------------------------------------------------------------------- helpers


def _check_timing(n_frames: int, fps: float) -> None:
    if int(n_frames) != n_frames or n_frames < 2:
        raise ValueError(f"n_frames must be an integer >= 2, got {n_frames!r}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive and finite, got {fps!r}")


def _smoothstep(s: FloatArray) -> FloatArray:
    """Cubic Hermite ``3s^2 - 2s^3`` of ``s`` clamped to [0, 1]; exactly 0 / 1 outside."""
    s = np.clip(s, 0.0, 1.0)
    return np.asarray(s * s * (3.0 - 2.0 * s), dtype=np.float64)


def _translation(t: FloatArray) -> FloatArray:
    """(...,3) offsets -> (...,4,4) homogeneous translation matrices."""
    M = np.zeros((*t.shape[:-1], 4, 4), dtype=np.float64)
    M[..., [0, 1, 2, 3], [0, 1, 2, 3]] = 1.0
    M[..., :3, 3] = t
    return M


def _rotation_z(theta: FloatArray) -> FloatArray:
    """(T,) angles in radians -> (T,4,4) homogeneous rotations about +Z (right-handed)."""
    c, s = np.cos(theta), np.sin(theta)
    M = np.zeros((theta.shape[0], 4, 4), dtype=np.float64)
    M[:, 0, 0], M[:, 0, 1] = c, -s
    M[:, 1, 0], M[:, 1, 1] = s, c
    M[:, 2, 2] = M[:, 3, 3] = 1.0
    return M


def _rotation_axis_angle(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """Rodrigues: unit (3,) axis and (T,) angles in radians -> (T,3,3) rotation matrices."""
    K = np.array(
        [[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]],
        dtype=np.float64,
    )
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return np.asarray(np.eye(3) + s * K + (1.0 - c) * (K @ K), dtype=np.float64)


def _revolution_mesh(
    radius: FloatArray, height: FloatArray, *, y_bottom: float, y_top: float, n_seg: int
) -> tuple[FloatArray, IntArray]:
    """Closed triangle mesh of a surface of revolution about +Y.

    Parameters
    ----------
    radius, height : (J,) float64 arrays
        Profile rings from bottom to top: ring ``j`` is a circle of radius ``radius[j] > 0``
        at height ``height[j]`` sampled by ``n_seg`` vertices. Consecutive profile points
        (poles included) must be distinct.
    y_bottom, y_top : float
        Heights of the two poles (single vertices on the axis).
    n_seg : int
        Vertices per ring (>= 3).

    Returns
    -------
    V : (2 + J*n_seg, 3) float64 array
        Vertex 0 is the bottom pole, vertex ``1 + j*n_seg + k`` ring ``j`` at angle
        ``2 pi k / n_seg``, the last vertex the top pole.
    F : (2*J*n_seg, 3) int64 array
        Triangles, counter-clockwise seen from outside (outward normals).
    """
    J = radius.shape[0]
    phi = 2.0 * np.pi * np.arange(n_seg, dtype=np.float64) / n_seg
    ring = np.stack(
        [
            radius[:, None] * np.cos(phi)[None, :],
            np.broadcast_to(height[:, None], (J, n_seg)),
            radius[:, None] * np.sin(phi)[None, :],
        ],
        axis=-1,
    ).reshape(-1, 3)
    V = np.concatenate([[[0.0, y_bottom, 0.0]], ring, [[0.0, y_top, 0.0]]]).astype(np.float64)

    top = 1 + J * n_seg
    k = np.arange(n_seg, dtype=np.int64)
    k1 = (k + 1) % n_seg
    bottom_fan = np.stack([np.zeros(n_seg, dtype=np.int64), 1 + k, 1 + k1], axis=1)
    top_fan = np.stack(
        [np.full(n_seg, top, dtype=np.int64), 1 + (J - 1) * n_seg + k1, 1 + (J - 1) * n_seg + k],
        axis=1,
    )
    j = np.arange(J - 1, dtype=np.int64)[:, None]
    a = (1 + j * n_seg + k).ravel()  # ring j, segment k
    b = (1 + (j + 1) * n_seg + k).ravel()  # ring j+1, segment k
    c = (1 + j * n_seg + k1).ravel()  # ring j, segment k+1
    d = (1 + (j + 1) * n_seg + k1).ravel()  # ring j+1, segment k+1
    quads = np.stack([np.stack([a, b, c], axis=1), np.stack([c, b, d], axis=1)], axis=1)
    F = np.concatenate([bottom_fan, quads.reshape(-1, 3), top_fan]).astype(np.int64)
    return V, F


def _two_bone_profile(
    *, n_seg: int, n_cap: int, n_body: int, rounded: bool
) -> tuple[FloatArray, FloatArray]:
    """Profile rings of the two-bone shape: ``n_cap`` rings per cap, ``n_body - 1`` inside.

    ``rounded=True`` gives hemispherical caps (a capsule), ``False`` flat discs (a cylinder
    whose rims are rings of the profile, so the edges stay sharp).
    """
    L, R = TWO_BONE_LENGTH, TWO_BONE_RADIUS
    u = np.arange(1, n_cap + 1, dtype=np.float64) / n_cap  # 0 < u <= 1, rim / equator last
    if rounded:
        alpha = 0.5 * np.pi * u
        cap_r = R * np.sin(alpha)
        cap_y = R * (1.0 - np.cos(alpha))
        y0, y1 = R, L - R
    else:
        cap_r = R * u
        cap_y = np.zeros(n_cap, dtype=np.float64)
        y0, y1 = 0.0, L
    body_y = y0 + (y1 - y0) * np.arange(1, n_body, dtype=np.float64) / n_body
    radius = np.concatenate([cap_r, np.full(n_body - 1, R), cap_r[::-1]])
    height = np.concatenate([cap_y, body_y, L - cap_y[::-1]])
    return radius.astype(np.float64), height.astype(np.float64)


def two_bone_rest_world() -> FloatArray:
    """Rest-pose (bind) world matrices of the two-bone skeleton.

    Returns
    -------
    (2,4,4) float64 array
        Joint 0: identity (base at the origin); joint 1: translation to ``(0, L/2, 0)`` with
        ``L = TWO_BONE_LENGTH``. No rotation: the rest pose is the straight shape along +Y.
    """
    heads = np.array([[0.0, 0.0, 0.0], [0.0, 0.5 * TWO_BONE_LENGTH, 0.0]], dtype=np.float64)
    return _translation(heads)


def _two_bone_weights(rest: FloatArray) -> SkinWeights:
    """Smoothstep blend of bone 0 into bone 1 over the band ``|y - L/2| < R``."""
    half = TWO_BONE_RADIUS
    w1 = _smoothstep((rest[:, 1] - (0.5 * TWO_BONE_LENGTH - half)) / (2.0 * half))
    n = rest.shape[0]
    indices = np.tile(np.array([0, 1], dtype=np.int64), (n, 1))
    weights = np.stack([1.0 - w1, w1], axis=1)
    return SkinWeights(indices=indices, weights=weights)


def _as_run(rows: IntArray) -> slice | IntArray:
    """Sorted vertex indices as a slice when they are one run (no gather, no scattered
    write), else as they are."""
    if rows[-1] - rows[0] + 1 == rows.size:
        return slice(int(rows[0]), int(rows[-1]) + 1)
    return rows


def _linear_blend_skinning(
    rest: FloatArray,
    skinning: FloatArray,
    skin: SkinWeights,
    *,
    out: FloatArray | None = None,
    on_block: Any = None,
) -> FloatArray:
    """Posed positions ``(T,n,3)`` from rest ``(n,3)`` and ``(T,B,4,4)`` skinning matrices
    (``world @ inv(rest_world)``), looping over bones only, into ``out`` when given (e.g.
    a writable memory map), ``on_block(t0, t1)`` called after each block of frames."""
    n = rest.shape[0]
    B = skinning.shape[1]
    W = np.zeros((n, B), dtype=np.float64)
    np.add.at(
        W, (np.repeat(np.arange(n), skin.n_influences), skin.indices.ravel()), skin.weights.ravel()
    )
    T = skinning.shape[0]
    X = np.zeros((T, n, 3), dtype=np.float64) if out is None else out
    # frames a block at a time (about 32 MB of temporaries), so that a long clip of a large
    # mesh is built with little more memory than its positions; within a block the bones
    # in order, so each position is the same sum whatever the block size
    step = max(1, (1 << 22) // max(1, 3 * n))
    # A vertex bone b alone moves (weight exactly 1, the others 0) is posed straight into
    # X: ``rest @ R^T + t``, the bits that ``0 + (rest @ R^T + t) * 1`` gives. The others
    # sum their bones' weighted poses, the bones in order.
    used = W != 0
    alone = (W == 1.0) & (np.count_nonzero(used, axis=1) == 1)[:, None]
    sels, blends = [], []
    for b in range(B):
        for rows, into in (
            (np.flatnonzero(alone[:, b]), sels),
            (np.flatnonzero(used[:, b] & ~alone[:, b]), blends),
        ):
            if rows.size:
                into.append((b, _as_run(rows)))
    mixed = np.flatnonzero(used.any(axis=1) & ~alone.any(axis=1))
    unmoved = np.flatnonzero(~used.any(axis=1))  # in no bone's group: at the origin
    for t0 in range(0, T, step):
        t = slice(t0, min(T, t0 + step))
        for b, sel in sels:
            if isinstance(sel, slice):
                np.matmul(rest[sel], skinning[t, b, :3, :3].transpose(0, 2, 1), out=X[t, sel])
                X[t, sel] += skinning[t, b, None, :3, 3]
            else:
                posed = np.matmul(rest[sel], skinning[t, b, :3, :3].transpose(0, 2, 1))
                posed += skinning[t, b, None, :3, 3]
                X[t, sel] = posed
        if out is not None:
            X[t, mixed] = 0.0
            X[t, unmoved] = 0.0  # a block at a time: a mapped out is never touched whole
        for b, sel in blends:
            posed = np.matmul(rest[sel], skinning[t, b, :3, :3].transpose(0, 2, 1))
            posed += skinning[t, b, None, :3, 3]
            posed *= W[sel, b][None, :, None]
            X[t, sel] += posed
        if on_block is not None:
            on_block(t.start, t.stop)
    return X


def _two_bone_animation(
    name: str,
    rest: FloatArray,
    F: IntArray,
    *,
    root_x: FloatArray,
    bend: FloatArray,
    fps: float,
    positions_file: str | os.PathLike[str] | None = None,
) -> AnimatedMesh:
    """Skin ``rest`` to a two-bone skeleton whose root slides to ``root_x`` (T,) along +X
    and whose joint 1 turns by ``bend`` (T,) radians about +Z (the positions into
    ``positions_file``: see :func:`two_bone_cylinder`)."""
    T = root_x.shape[0]
    L = TWO_BONE_LENGTH
    rest_world = two_bone_rest_world()
    offset = np.zeros((T, 3), dtype=np.float64)
    offset[:, 0] = root_x
    world0 = _translation(offset)
    world1 = world0 @ rest_world[1] @ _rotation_z(bend)
    world = np.stack([world0, world1], axis=1)  # (T,2,4,4)
    skinning = world @ np.linalg.inv(rest_world)[None]

    skin = _two_bone_weights(rest)
    if positions_file is None:
        X = _linear_blend_skinning(rest, skinning, skin)
    else:
        X = _skin_into_file(rest, skinning, skin, Path(positions_file))

    heads = world[:, :, :3, 3]
    tails = np.empty_like(heads)
    tails[:, 0] = heads[:, 1]
    tails[:, 1] = world1[:, :3, :3] @ np.array([0.0, 0.5 * L, 0.0]) + world1[:, :3, 3]
    skeleton = Skeleton(
        joint_names=TWO_BONE_JOINTS,
        parents=np.array([-1, 0], dtype=np.int64),
        heads=heads,
        tails=tails,
        world=world,
    )
    return AnimatedMesh(
        X=X,
        F=F,
        fps=fps,
        times=np.arange(T, dtype=np.float64) / fps,
        rest=rest,
        skeleton=skeleton,
        skin=skin,
        part_names=(name,),
        source=f"builtin:{name}",
        clip=name,
        clips=(name,),
        # built from finite matrices; a mapped clip is not read again just to check it
        positions_checked=positions_file is not None,
    )


def _skin_into_file(
    rest: FloatArray, skinning: FloatArray, skin: SkinWeights, path: Path
) -> FloatArray:
    """:func:`_linear_blend_skinning` into the ``.npy`` file ``path`` (created), a block of
    frames at a time, each block written back and let go of (``msync`` then
    ``madvise(MADV_DONTNEED)``), so that the clip need not fit in memory; returns the file
    mapped read-only."""
    import mmap

    from harness.io.mapped import mapping_of

    shape = (skinning.shape[0], rest.shape[0], 3)
    out = np.lib.format.open_memmap(path, mode="w+", dtype=np.float64, shape=shape)
    mm = mapping_of(out)

    def written(t0: int, t1: int) -> None:
        out.flush()  # msync: the block is in the file ...
        if mm is not None and hasattr(mmap, "MADV_DONTNEED"):
            mm.madvise(mmap.MADV_DONTNEED)  # ... so its pages may leave this process

    _linear_blend_skinning(rest, skinning, skin, out=out, on_block=written)
    out.flush()
    return np.asarray(np.load(path, mmap_mode="r"))


def _capsule_mesh(resolution: int) -> tuple[FloatArray, IntArray]:
    if int(resolution) != resolution or resolution < 8:
        raise ValueError(f"resolution must be an integer >= 8, got {resolution!r}")
    R, L = TWO_BONE_RADIUS, TWO_BONE_LENGTH
    spacing = 2.0 * np.pi * R / resolution
    n_cap = max(2, round(0.5 * np.pi * R / spacing))
    n_body = max(2, round((L - 2.0 * R) / spacing))
    radius, height = _two_bone_profile(n_seg=resolution, n_cap=n_cap, n_body=n_body, rounded=True)
    return _revolution_mesh(radius, height, y_bottom=0.0, y_top=L, n_seg=resolution)


# --------------------------------------------------------------------------- builders


def capsule_bend_translate(
    *, n_frames: int = 48, fps: float = 24.0, resolution: int = 32
) -> AnimatedMesh:
    """Two-bone capsule bending at its middle joint while translating (Fig. 3a).

    Parameters
    ----------
    n_frames : int
        Number of frames ``T`` (>= 2).
    fps : float
        Frames per second.
    resolution : int
        Vertices around the axis (>= 8); rings along the axis are spaced to give nearly
        square quads. The default gives 1 474 vertices and 2 944 triangles.

    Returns
    -------
    AnimatedMesh
        ``source="builtin:capsule_bend"``, two-bone skeleton (see the module docstring).
        With ``s = f / (T-1)`` in [0, 1], the root slides along +X from ``x = -2`` to
        ``x = +2`` with a smoothstep ease-in / ease-out, and bone 1 swings about +Z by
        ``60° sin(2 pi s)`` (straight at the first and last frames).
    """
    _check_timing(n_frames, fps)
    rest, F = _capsule_mesh(resolution)
    s = np.linspace(0.0, 1.0, n_frames)
    root_x = -0.5 * _TRAVEL + _TRAVEL * _smoothstep(s)
    bend = np.radians(_BEND_AMPLITUDE_DEG) * np.sin(2.0 * np.pi * s)
    return _two_bone_animation("capsule_bend", rest, F, root_x=root_x, bend=bend, fps=fps)


def capsule_translate(
    *, n_frames: int = 48, fps: float = 24.0, resolution: int = 32, lean_deg: float = 30.0
) -> AnimatedMesh:
    """Two-bone capsule in a fixed bend translating at constant speed along +X (Fig. 4a).

    Parameters
    ----------
    n_frames : int
        Number of frames ``T`` (>= 2).
    fps : float
        Frames per second.
    resolution : int
        Vertices around the axis (>= 8); see :func:`capsule_bend_translate`.
    lean_deg : float
        Angle in degrees between bone 1 and the motion direction +X, measured towards +Y:
        30° leans bone 1 forward so that its motion is mostly collinear with it
        (``(b . v)^2 = 0.75`` in Eq. (3)). Bone 0 stays vertical.

    Returns
    -------
    AnimatedMesh
        ``source="builtin:capsule_translate"``: the root moves linearly from ``x = -2`` to
        ``x = +2``; joint 1 holds a constant rotation of ``lean_deg - 90°`` about +Z.
    """
    _check_timing(n_frames, fps)
    rest, F = _capsule_mesh(resolution)
    root_x = np.linspace(-0.5 * _TRAVEL, 0.5 * _TRAVEL, n_frames)
    bend = np.full(n_frames, np.radians(lean_deg) - 0.5 * np.pi)
    return _two_bone_animation("capsule_translate", rest, F, root_x=root_x, bend=bend, fps=fps)


def two_bone_cylinder(
    *,
    n_vertices: int = 31_000,
    n_frames: int = 100,
    fps: float = 24.0,
    positions_file: str | os.PathLike[str] | None = None,
) -> AnimatedMesh:
    """Dense closed two-bone cylinder bending and translating: the benchmark scene.

    Parameters
    ----------
    n_vertices : int
        Target vertex count (>= 200); the result is within ``n_seg / 2`` of it, where
        ``n_seg ~ sqrt(0.63 n_vertices)`` is the number of vertices around the axis (about
        0.2 % off for the default).
    n_frames : int
        Number of frames ``T`` (>= 2).
    fps : float
        Frames per second.
    positions_file : path, optional
        Build the positions into this ``.npy`` file instead of memory, a block of frames
        at a time (for clips larger than memory, e.g. ``smear bench --scale``'s 1M x 300):
        ``X`` is then the file memory-mapped read-only, and nothing holds the whole clip.

    Returns
    -------
    AnimatedMesh
        ``source="builtin:cylinder"``: radius 0.25, length 2, flat caps (triangulated discs
        with a centre vertex), two-bone skeleton; same motion as
        :func:`capsule_bend_translate` (ease-in/out slide from ``x = -2`` to ``+2``, bone 1
        swinging ``±60°`` about +Z).
    """
    _check_timing(n_frames, fps)
    if int(n_vertices) != n_vertices or n_vertices < 200:
        raise ValueError(f"n_vertices must be an integer >= 200, got {n_vertices!r}")
    R, L = TWO_BONE_RADIUS, TWO_BONE_LENGTH
    # square quads: rings / n_seg ~ profile length / circumference
    n_seg = max(8, round(math.sqrt((n_vertices - 2) * 2.0 * math.pi * R / (L + 2.0 * R))))
    n_rings = max(5, round((n_vertices - 2) / n_seg))
    n_cap = max(2, round(n_rings * R / (L + 2.0 * R)))
    n_body = n_rings - 2 * n_cap + 1
    radius, height = _two_bone_profile(n_seg=n_seg, n_cap=n_cap, n_body=n_body, rounded=False)
    rest, F = _revolution_mesh(radius, height, y_bottom=0.0, y_top=L, n_seg=n_seg)
    s = np.linspace(0.0, 1.0, n_frames)
    root_x = -0.5 * _TRAVEL + _TRAVEL * _smoothstep(s)
    bend = np.radians(_BEND_AMPLITUDE_DEG) * np.sin(2.0 * np.pi * s)
    return _two_bone_animation(
        "cylinder", rest, F, root_x=root_x, bend=bend, fps=fps, positions_file=positions_file
    )


def _icosahedron_directions() -> tuple[FloatArray, FloatArray]:
    """Unit vertex directions (12,3) and face-centre directions (20,3) of an icosahedron."""
    g = (1.0 + math.sqrt(5.0)) / 2.0
    base = np.array([[0.0, 1.0, g], [0.0, -1.0, g], [0.0, 1.0, -g], [0.0, -1.0, -g]])
    verts = np.concatenate([np.roll(base, r, axis=1) for r in range(3)])  # cyclic perms
    verts /= np.linalg.norm(verts, axis=1, keepdims=True)
    # face centres of an icosahedron = vertices of the dual dodecahedron
    cube = np.array(np.meshgrid([-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0])).reshape(3, -1).T
    rect = np.array(
        [[0.0, 1.0 / g, g], [0.0, -1.0 / g, g], [0.0, 1.0 / g, -g], [0.0, -1.0 / g, -g]]
    )
    dodeca = np.concatenate([cube, *(np.roll(rect, r, axis=1) for r in range(3))])
    dodeca /= np.linalg.norm(dodeca, axis=1, keepdims=True)
    return verts.astype(np.float64), dodeca.astype(np.float64)


def _spiky_radius(d: FloatArray) -> FloatArray:
    """Radius of the thrown object along unit directions ``d`` (n,3): a ball of radius 0.8
    with 12 spikes (+0.45), 20 deep dents (-0.3) between them and fine bumps (±0.025)."""
    spikes, dents = _icosahedron_directions()
    r = 0.8 + 0.45 * np.exp((d @ spikes.T - 1.0) / 0.035).sum(axis=1)
    r -= 0.3 * np.exp((d @ dents.T - 1.0) / 0.02).sum(axis=1)
    r += 0.025 * np.sin(25.0 * d[:, 0]) * np.sin(23.0 * d[:, 1]) * np.sin(27.0 * d[:, 2])
    return np.asarray(r, dtype=np.float64)


def thrown_object(
    *,
    n_frames: int = 24,
    fps: float = 24.0,
    resolution: int = 128,
    spin_turns: float = 1.5,
) -> AnimatedMesh:
    """Rigid spiky, dented, bumpy object thrown along a parabola while spinning (Fig. 6a).

    Parameters
    ----------
    n_frames : int
        Number of frames ``T`` (>= 2).
    fps : float
        Frames per second.
    resolution : int
        Vertices around the longitude (>= 16); ``resolution // 2 - 1`` latitude rings.
        The default gives 8 066 vertices and 16 128 triangles.
    spin_turns : float
        Full turns about a fixed tilted axis over the whole throw.

    Returns
    -------
    AnimatedMesh
        ``source="builtin:thrown"``, no skeleton. The rest shape is a star-shaped radial
        displacement of a UV sphere (radius 0.5 to 1.16 scene units): 12 spikes along the
        icosahedron vertices, 20 deep dents along its face centres and a fine sine bump
        pattern, so it has concavities and high-frequency detail. Over the duration
        ``D = (T-1)/fps`` the vertex centroid follows ``c(t) = c0 + v0 t + g t^2 / 2`` from
        ``(-3, 0, 0)`` to ``(3, 0, 0)`` through an apex of height 2 at ``t = D/2``; the shape
        rotates rigidly about its centroid at constant angular speed.
    """
    _check_timing(n_frames, fps)
    if int(resolution) != resolution or resolution < 16:
        raise ValueError(f"resolution must be an integer >= 16, got {resolution!r}")
    n_rings = resolution // 2 - 1
    polar = np.pi * np.arange(1, n_rings + 1, dtype=np.float64) / (n_rings + 1)
    sphere, F = _revolution_mesh(
        np.sin(polar), -np.cos(polar), y_bottom=-1.0, y_top=1.0, n_seg=resolution
    )
    rest = sphere * _spiky_radius(sphere)[:, None]  # |sphere rows| == 1

    times = np.arange(n_frames, dtype=np.float64) / fps
    duration = times[-1]
    apex, half_range = 2.0, 3.0
    g = np.array([0.0, -8.0 * apex / duration**2, 0.0])
    v0 = np.array([2.0 * half_range / duration, 4.0 * apex / duration, 0.0])
    c0 = np.array([-half_range, 0.0, 0.0])
    centre = c0 + times[:, None] * v0 + 0.5 * times[:, None] ** 2 * g  # (T,3)

    axis = np.array([0.3, 0.4, 1.0])
    axis /= np.linalg.norm(axis)
    rotation = _rotation_axis_angle(axis, 2.0 * np.pi * spin_turns * times / duration)
    local = rest - rest.mean(axis=0)
    X = np.einsum("nj,tij->tni", local, rotation) + centre[:, None, :]
    return AnimatedMesh(
        X=X,
        F=F,
        fps=fps,
        times=times,
        rest=rest,
        part_names=("thrown",),
        source="builtin:thrown",
        clip="thrown",
        clips=("thrown",),
    )


BUILTINS: dict[str, Callable[..., AnimatedMesh]] = {
    "capsule_bend": capsule_bend_translate,
    "capsule_translate": capsule_translate,
    "thrown": thrown_object,
    "cylinder": two_bone_cylinder,
}


def load_builtin(name: str, *, fps: float = 24.0, n_frames: int | None = None) -> AnimatedMesh:
    """Build the built-in animation ``name`` (a key of :data:`BUILTINS`).

    Parameters
    ----------
    name : str
        ``"capsule_bend"``, ``"capsule_translate"``, ``"thrown"`` or ``"cylinder"``.
    fps : float
        Frames per second.
    n_frames : int or None
        Number of frames; ``None`` keeps the builder's default.

    Raises
    ------
    ValueError
        For an unknown name; the message lists the valid ones.
    InputError
        When ``n_frames`` frames would not fit the memory budget of :mod:`harness.budget`
        (checked on a 2-frame build, before the frames are allocated).
    """
    try:
        builder = BUILTINS[name]
    except KeyError:
        valid = ", ".join(sorted(BUILTINS))
        raise ValueError(f"unknown builtin animation {name!r}; valid names: {valid}") from None
    if n_frames is None:
        return builder(fps=fps)
    if isinstance(n_frames, int) and not isinstance(n_frames, bool) and n_frames > 2:
        from harness.budget import check_frames

        n = builder(fps=fps, n_frames=2).n_vertices
        check_frames(f"builtin:{name}", f"{n_frames} frames", n_frames, n)
    return builder(fps=fps, n_frames=n_frames)
