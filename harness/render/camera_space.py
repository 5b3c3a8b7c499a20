"""Camera-to-world matrices of the render camera at every frame, for camera-space smears
(:mod:`smear.camera`): the scene's fixed or follow camera, or the input's animated glTF
camera (``[camera] path = "gltf"``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.render.framing import camera_basis
from harness.render.scene import CameraPose, CameraSpec, camera_path, gltf_camera

FloatArray = NDArray[np.float64]


def pose_matrix(pose: CameraPose) -> FloatArray:
    """The camera-to-world matrix of ``pose``: columns right, up, backward (the camera
    looks along its -z, right-handed) and the origin."""
    o = np.asarray(pose.origin, dtype=np.float64)
    r, u, f = camera_basis(o - np.asarray(pose.target, dtype=np.float64), pose.up)
    M = np.eye(4)
    M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = r, u, -f, o
    return M


def camera_matrices(
    X: FloatArray, spec: CameraSpec, *, aspect: float = 1.0, anim: Any = None
) -> FloatArray:
    """``(T,4,4)``: the scene camera of each frame of the animation ``X`` ``(T,n,3)``
    (``fixed``: one camera framing every frame; ``follow``: tracking the subject), as
    :func:`harness.render.scene.camera_path` places it for renders; ``gltf``: the world
    matrices of the camera node of ``anim`` that renders look through
    (:func:`harness.render.scene.gltf_camera`; any projection)."""
    if spec.path == "gltf":
        _, cam = gltf_camera(anim, spec)
        T = np.asarray(X).shape[0]
        if cam.n_frames != T:
            raise ValueError(f"the glTF camera has {cam.n_frames} frames, the animation {T}")
        return np.array(cam.world, dtype=np.float64)
    poses = camera_path(np.asarray(X, dtype=np.float64), spec, aspect=aspect)
    return np.stack([pose_matrix(p) for p in poses])  # one per frame


def scene_camera(anim: Any, scene: Any = None) -> tuple[FloatArray, str]:
    """``(matrices, path)``: the camera of ``scene`` (default the studio scene) at every
    frame of ``anim``, for a style with ``camera_space``."""
    from harness.render.scene import SceneSpec

    sc = scene if scene is not None else SceneSpec()
    aspect = sc.render.width / sc.render.height
    return camera_matrices(anim.X, sc.camera, aspect=aspect, anim=anim), str(sc.camera.path)
