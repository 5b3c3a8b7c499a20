"""Camera-space smears: the motion seen by the camera, not the motion in the world.

With a camera whose world matrix at frame ``f`` is ``C(f)`` (4x4, camera to world), every
position and bone extremity is expressed in the camera's frame, ``x_c = C(f)^-1 x``; the
weights (Sec. 2.1) and the Catmull-Rom trajectories (Eq. 6) are computed there, and the
results are mapped back to world space with the camera of the frame they show,
``x = C(f) x_c`` (for a held frame of stepped timing, the camera of the held input frame,
so the held pose stays put in the world). A still object under a camera panning right
then smears exactly like the object moving left under a still camera. (The authors'
add-on subtracts the camera location, rotates by the camera's Euler angles instead of
their inverse and flips z; this uses the inverse of the world matrix.)
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from smear.animation import AnimatedMesh, AnimationError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _check(world: FloatArray, T: int) -> FloatArray:
    C = np.asarray(world, dtype=np.float64)
    if C.shape != (T, 4, 4):
        raise AnimationError(f"camera matrices must be ({T},4,4), got {C.shape}")
    if not np.isfinite(C).all():
        raise AnimationError("camera matrices contain NaN or infinite values")
    det = np.linalg.det(C[:, :3, :3])
    if (np.abs(det) < 1e-12).any():
        raise AnimationError("camera matrices must be invertible")
    return C


def transform_points(M: NDArray[np.floating], P: FloatArray) -> FloatArray:
    """``M`` ``(T,4,4)`` applied to points ``P`` ``(T,...,3)`` frame by frame (affine)."""
    P = np.asarray(P, dtype=np.float64)
    T = P.shape[0]
    flat = P.reshape(T, -1, 3)
    out = np.matmul(flat, np.swapaxes(M[:, :3, :3], 1, 2)) + M[:, None, :3, 3]
    return np.asarray(out.reshape(P.shape), dtype=np.float64)


def to_camera_space(anim: AnimatedMesh, world: FloatArray) -> AnimatedMesh:
    """``anim`` with positions, rest pose (first camera), bones and its own cameras
    (``anim.cameras``) in the camera's frame."""
    C = _check(world, anim.n_frames)
    inv = np.asarray(np.linalg.inv(C), dtype=np.float64)
    changes: dict[str, object] = {
        "X": transform_points(inv, anim.X),
        "rest": transform_points(inv[:1], np.asarray(anim.rest)[None])[0],
        "positions_checked": False,  # new positions: checked again (an overflow is caught)
    }
    if anim.skeleton is not None:
        sk = anim.skeleton
        changes["skeleton"] = dataclasses.replace(
            sk,
            heads=transform_points(inv, sk.heads),
            tails=transform_points(inv, sk.tails),
            world=None if sk.world is None else np.matmul(inv[:, None], sk.world),
        )
    if anim.cameras:
        changes["cameras"] = {
            name: dataclasses.replace(cam, world=np.matmul(inv, cam.world))
            for name, cam in anim.cameras.items()
        }
    return dataclasses.replace(anim, **changes)  # type: ignore[arg-type]


def from_camera_space(P: FloatArray, world: FloatArray, frames: IntArray) -> FloatArray:
    """Points ``P`` ``(S,...,3)`` of output frames showing input ``frames`` ``(S,)`` back in
    world space."""
    C = np.asarray(world, dtype=np.float64)[np.asarray(frames, dtype=np.int64)]
    return transform_points(C, P)


def lines_from_camera_space(
    points: FloatArray,
    frame_offsets: IntArray,
    line_offsets: IntArray,
    world: FloatArray,
    frames: IntArray,
) -> FloatArray:
    """Motion-line points ``(N,3)`` back in world space, each with its frame's camera."""
    lines_per_frame = np.diff(np.asarray(frame_offsets, dtype=np.int64)).astype(np.int64)
    line_frame = np.repeat(np.arange(lines_per_frame.size), lines_per_frame)
    point_line = np.repeat(
        np.arange(line_frame.size),
        np.diff(np.asarray(line_offsets, dtype=np.int64)).astype(np.int64),
    )
    C = np.asarray(world, dtype=np.float64)[np.asarray(frames, np.int64)[line_frame[point_line]]]
    P = np.asarray(points, dtype=np.float64)
    return np.asarray(np.einsum("nij,nj->ni", C[:, :3, :3], P) + C[:, :3, 3], dtype=np.float64)
