"""In-memory model of an animated mesh of fixed topology.

Everything here is plain data plus validation: no file I/O. Loaders in ``harness/`` build
these objects; the deformation core in ``smear/`` reads them.

Conventions (see ``../shared/STYLE.md``): positions ``float64``, indices ``int64``,
animations frame-major ``X : (T,n,3)``, skinning weights sparse ``(n,k)`` indices plus
weights (unused slots have weight 0 and index 0).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class AnimationError(ValueError):
    """An animated mesh is malformed (wrong shapes, non-finite values, bad indices)."""


def _frozen(a: NDArray[Any]) -> NDArray[Any]:
    """``a`` C-contiguous and read-only: ``a`` itself, or a view of it, when it is already
    C-contiguous (a memory-mapped array stays mapped), else a copy."""
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


#: Bytes of positions checked for finiteness at a time (a few frames; the check's
#: temporary is an eighth of it), so the check never allocates a ``(T,n,3)`` array.
FINITE_BLOCK_BYTES = 1 << 22


def _check_finite_positions(X: FloatArray, where: str) -> None:
    """Raise :class:`AnimationError` naming the first frame and vertex of ``X`` ``(T,n,3)``
    that is NaN or infinite; ``X`` is checked a block of frames at a time."""
    T, n, _ = X.shape
    step = max(1, FINITE_BLOCK_BYTES // (n * 3 * X.itemsize))
    for t0 in range(0, T, step):
        block = X[t0 : t0 + step]
        if np.isfinite(block).all():
            continue
        bad = np.argwhere(~np.isfinite(block).all(axis=2))[0]
        raise AnimationError(
            f"{where}: positions contain NaN or infinite values "
            f"(first at frame {t0 + int(bad[0])}, vertex {int(bad[1])})"
        )


@dataclass(frozen=True)
class Skeleton:
    """Joints of a skeleton, posed over ``T`` frames.

    Attributes
    ----------
    joint_names : tuple of B str
    parents : (B,) int64 array
        Index of each joint's parent joint, ``-1`` for a root.
    heads : (T,B,3) float64 array
        Bone head = joint world origin at each frame.
    tails : (T,B,3) float64 array
        Bone tail at each frame (see the loader for the rule it uses). A bone whose tail
        equals its head has zero length: the bone-axis constraint is then not applied.
    world : (T,B,4,4) float64 array or None
        Joint world transforms, when known (glTF); ``None`` for caches without them.
    """

    joint_names: tuple[str, ...]
    parents: IntArray
    heads: FloatArray
    tails: FloatArray
    world: FloatArray | None = None

    def __post_init__(self) -> None:
        B = len(self.joint_names)
        parents = np.asarray(self.parents, dtype=np.int64)
        heads = np.asarray(self.heads, dtype=np.float64)
        tails = np.asarray(self.tails, dtype=np.float64)
        if parents.shape != (B,):
            raise AnimationError(f"skeleton parents has shape {parents.shape}, expected ({B},)")
        if heads.ndim != 3 or heads.shape[1:] != (B, 3):
            raise AnimationError(f"bone heads have shape {heads.shape}, expected (T,{B},3)")
        if tails.shape != heads.shape:
            raise AnimationError(f"bone tails have shape {tails.shape}, expected {heads.shape}")
        if B and (parents.min() < -1 or parents.max() >= B):
            raise AnimationError("skeleton parents index outside [-1, B)")
        if not (np.isfinite(heads).all() and np.isfinite(tails).all()):
            raise AnimationError("bone heads or tails contain NaN or infinite values")
        object.__setattr__(self, "parents", _frozen(parents))
        object.__setattr__(self, "heads", _frozen(heads))
        object.__setattr__(self, "tails", _frozen(tails))
        if self.world is not None:
            world = np.asarray(self.world, dtype=np.float64)
            if world.shape != (heads.shape[0], B, 4, 4):
                raise AnimationError(
                    f"joint world transforms have shape {world.shape}, "
                    f"expected ({heads.shape[0]},{B},4,4)"
                )
            object.__setattr__(self, "world", _frozen(world))

    @property
    def n_bones(self) -> int:
        return len(self.joint_names)


@dataclass(frozen=True)
class SkinWeights:
    """Sparse skinning weights: vertex ``i`` is influenced by bone ``indices[i,s]`` with
    weight ``weights[i,s]`` for each slot ``s``.

    Attributes
    ----------
    indices : (n,k) int64 array
    weights : (n,k) float64 array
        Non-negative; each row sums to 1, or to 0 for a vertex no bone influences.
    """

    indices: IntArray
    weights: FloatArray

    def __post_init__(self) -> None:
        idx = np.asarray(self.indices, dtype=np.int64)
        w = np.asarray(self.weights, dtype=np.float64)
        if idx.ndim != 2 or idx.shape != w.shape:
            raise AnimationError(
                f"skin indices {idx.shape} and weights {w.shape} must both be (n,k)"
            )
        if not np.isfinite(w).all():
            raise AnimationError("skin weights contain NaN or infinite values")
        if (w < 0).any():
            raise AnimationError("skin weights contain negative values")
        if idx.size and idx.min() < 0:
            raise AnimationError("skin indices contain negative values")
        object.__setattr__(self, "indices", _frozen(idx))
        object.__setattr__(self, "weights", _frozen(w))

    @property
    def n_influences(self) -> int:
        return int(self.indices.shape[1])

    def row_sums(self) -> FloatArray:
        return np.asarray(self.weights.sum(axis=1), dtype=np.float64)


#: Projections of :class:`Camera` (the glTF camera types).
PROJECTIONS = ("perspective", "orthographic")


def _positive(value: float | None, what: str, *, optional: bool = False) -> None:
    if value is None and optional:
        return
    if value is None or isinstance(value, bool) or not (np.isfinite(value) and value > 0):
        raise AnimationError(f"{what} must be a finite positive number, got {value!r}")


@dataclass(frozen=True)
class Camera:
    """A camera of the scene, animated over ``T`` frames (a glTF camera node).

    Attributes
    ----------
    world : (T,4,4) float64 array
        Camera-to-world matrix at each frame: columns right, up, backward (the camera looks
        along its local ``-z`` with ``+y`` up, as in glTF) and the origin. The glTF loader
        removes any scale, so the rotation part is orthonormal; here it only has to be
        invertible (:func:`smear.camera.to_camera_space` may express it in another frame).
    projection : {"perspective", "orthographic"}
    yfov : float
        Vertical field of view in radians, in ``(0, pi)`` (``perspective``; 0 otherwise).
    znear : float
        Distance to the near clipping plane (``> 0`` for ``perspective``, ``>= 0`` else).
    zfar : float or None
        Distance to the far clipping plane (``> znear``); ``None``: infinite
        (``perspective`` only).
    aspect_ratio : float or None
        Width over height the camera was made for (``None``: the viewport's).
    xmag, ymag : float
        Half width and half height of an ``orthographic`` view (non-zero; 0 otherwise).
    """

    world: FloatArray
    projection: str = "perspective"
    yfov: float = 0.0
    znear: float = 0.0
    zfar: float | None = None
    aspect_ratio: float | None = None
    xmag: float = 0.0
    ymag: float = 0.0

    def __post_init__(self) -> None:
        M = np.asarray(self.world, dtype=np.float64)
        if M.ndim != 3 or M.shape[1:] != (4, 4) or M.shape[0] == 0:
            raise AnimationError(f"camera matrices have shape {M.shape}, expected (T,4,4)")
        if not np.isfinite(M).all():
            raise AnimationError("camera matrices contain NaN or infinite values")
        if (np.abs(np.linalg.det(M[:, :3, :3])) < 1e-12).any():
            raise AnimationError("camera matrices must be invertible")
        if self.projection not in PROJECTIONS:
            raise AnimationError(
                f"camera projection must be one of {', '.join(PROJECTIONS)}, "
                f"got {self.projection!r}"
            )
        numbers = {"yfov": self.yfov, "znear": self.znear, "xmag": self.xmag, "ymag": self.ymag}
        for name, value in numbers.items():
            if isinstance(value, bool) or not np.isfinite(value):
                raise AnimationError(f"camera {name} must be a finite number, got {value!r}")
        _positive(self.aspect_ratio, "camera aspect ratio", optional=True)
        if self.projection == "perspective":
            if not 0.0 < self.yfov < np.pi:
                raise AnimationError(f"camera yfov must lie in (0, pi) radians, got {self.yfov}")
            _positive(self.znear, "camera znear")
        else:
            if self.xmag == 0.0 or self.ymag == 0.0:
                raise AnimationError("an orthographic camera needs non-zero xmag and ymag")
            if self.znear < 0.0:
                raise AnimationError(f"camera znear must be >= 0, got {self.znear}")
            if self.zfar is None:
                raise AnimationError("an orthographic camera needs a finite zfar")
        if self.zfar is not None:
            _positive(self.zfar, "camera zfar")
            if not self.zfar > self.znear:
                raise AnimationError(
                    f"camera zfar ({self.zfar}) must be greater than znear ({self.znear})"
                )
        object.__setattr__(self, "world", _frozen(M))
        for name in ("yfov", "znear", "xmag", "ymag"):
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("zfar", "aspect_ratio"):
            value = getattr(self, name)
            object.__setattr__(self, name, None if value is None else float(value))

    @property
    def n_frames(self) -> int:
        return int(self.world.shape[0])

    def at_frames(self, idx: NDArray[np.integer[Any]] | slice) -> Camera:
        """The same camera at the frames ``idx`` only."""
        return replace(self, world=self.world[idx])


@dataclass(frozen=True)
class AnimatedMesh:
    """A triangle mesh of fixed connectivity animated over ``T`` frames.

    Attributes
    ----------
    X : (T,n,3) float64 array
        Vertex positions per frame, in scene units, sampled every ``1/fps`` seconds.
    F : (m,3) int64 array
        Triangles (polygons are triangulated by the loaders).
    fps : float
        Sampling rate in frames per second.
    times : (T,) float64 array
        Time of each frame in seconds (in the source's clock, e.g. glTF key times).
    rest : (n,3) float64 array
        Rest-pose vertex positions (no animation applied).
    skeleton : Skeleton or None
    skin : SkinWeights or None
        Present together with ``skeleton``; ``skin.indices`` index ``skeleton`` joints.
    part_ids : (n,) int64 array
        Which mesh part (glTF primitive instance, file, ...) each vertex comes from.
    part_names : tuple of str
        One name per part id; when empty, ``part0, part1, ...`` up to the largest id,
        which must then be below the vertex count.
    attributes : mapping str -> (n,...) array
        Extra per-vertex data (``TEXCOORD_0``, ``COLOR_0``, custom ``_NAME`` attributes).
    source : str
        Where it came from (a path, or ``builtin:NAME``), for messages and manifests.
    clip : str or None
        The animation clip that was sampled.
    clips : tuple of str
        Every clip the source offers.
    cameras : mapping str -> Camera
        The source's cameras (glTF camera nodes of the default scene, in scene order, keyed
        by node name), each with one world matrix per frame; empty when it has none.
    part_skinned : tuple of bool
        Whether the source binds each part by a skin (a glTF skinned primitive) rather
        than attaching it to a bone or node; empty when the source does not say. A skinned
        part all of whose vertices follow one bone moves like an attached one, so only the
        source can tell them apart (``smear info`` reports both).
    positions_checked : bool, keyword-only, default False
        The caller has already checked that ``X`` is finite (e.g. a memory-mapped cache
        checked a block at a time), so the check is skipped; carried by
        :func:`dataclasses.replace`, so only set it for positions derived from checked
        ones. Not part of ``==`` or ``repr``.

    Notes
    -----
    ``X`` is kept as given when it is already a C-contiguous float64 array (read-only
    views are taken, never copies): a memory-mapped ``X`` stays mapped. Its finiteness is
    checked a block of frames at a time (no ``(T,n,3)`` temporary).
    """

    X: FloatArray
    F: IntArray
    fps: float
    times: FloatArray
    rest: FloatArray
    skeleton: Skeleton | None = None
    skin: SkinWeights | None = None
    part_ids: IntArray | None = None
    part_names: tuple[str, ...] = ()
    attributes: Mapping[str, NDArray[Any]] = field(default_factory=dict)
    source: str = "<memory>"
    clip: str | None = None
    clips: tuple[str, ...] = ()
    cameras: Mapping[str, Camera] = field(default_factory=dict)
    part_skinned: tuple[bool, ...] = ()
    positions_checked: bool = field(default=False, kw_only=True, compare=False, repr=False)

    def __post_init__(self) -> None:
        X = np.asarray(self.X, dtype=np.float64)
        F = np.asarray(self.F)
        where = self.source
        if X.ndim != 3 or X.shape[2] != 3:
            raise AnimationError(f"{where}: positions have shape {X.shape}, expected (T,n,3)")
        T, n, _ = X.shape
        if T < 2:
            raise AnimationError(
                f"{where}: the animation has {T} frame(s); smear frames need at least 2"
            )
        if n == 0:
            raise AnimationError(f"{where}: the mesh has no vertices")
        if not self.positions_checked:
            _check_finite_positions(X, where)
        if F.ndim != 2 or F.shape[1] != 3:
            raise AnimationError(f"{where}: faces have shape {F.shape}, expected (m,3)")
        if not np.issubdtype(F.dtype, np.integer) and F.size:
            raise AnimationError(f"{where}: face indices are not integers ({F.dtype})")
        F = F.astype(np.int64, copy=False)
        if F.size and (F.min() < 0 or F.max() >= n):
            raise AnimationError(f"{where}: face indices outside [0, {n})")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise AnimationError(f"{where}: fps must be positive, got {self.fps}")
        times = np.asarray(self.times, dtype=np.float64)
        if times.shape != (T,):
            raise AnimationError(f"{where}: times have shape {times.shape}, expected ({T},)")
        rest = np.asarray(self.rest, dtype=np.float64)
        if rest.shape != (n, 3) or not np.isfinite(rest).all():
            raise AnimationError(f"{where}: rest positions must be finite with shape ({n},3)")
        if (self.skeleton is None) != (self.skin is None):
            raise AnimationError(f"{where}: a skeleton needs skin weights and vice versa")
        if self.skeleton is not None and self.skin is not None:
            if self.skeleton.heads.shape[0] != T:
                raise AnimationError(
                    f"{where}: skeleton has {self.skeleton.heads.shape[0]} frames, mesh has {T}"
                )
            if self.skin.indices.shape[0] != n:
                raise AnimationError(
                    f"{where}: skin weights cover {self.skin.indices.shape[0]} vertices, "
                    f"mesh has {n}"
                )
            if self.skin.indices.size and self.skin.indices.max() >= self.skeleton.n_bones:
                raise AnimationError(f"{where}: skin indices refer to missing bones")
        part_ids = (
            np.zeros(n, dtype=np.int64)
            if self.part_ids is None
            else np.asarray(self.part_ids, dtype=np.int64)
        )
        if part_ids.shape != (n,):
            raise AnimationError(f"{where}: part ids have shape {part_ids.shape}, expected ({n},)")
        if not self.part_names and (part_ids.min() < 0 or part_ids.max() >= n):
            # Default names part0..partP: bounded by the vertex count (a stray id of 1e9
            # must not build 1e9 names).
            raise AnimationError(
                f"{where}: part ids in [{part_ids.min()}, {part_ids.max()}] without part names; "
                f"ids must lie in [0, {n}) (the vertex count) unless the parts are named"
            )
        part_names = self.part_names or tuple(f"part{p}" for p in range(int(part_ids.max()) + 1))
        if part_ids.min() < 0 or part_ids.max() >= len(part_names):
            raise AnimationError(f"{where}: part ids outside the {len(part_names)} part names")
        part_skinned = tuple(bool(b) for b in self.part_skinned)
        if part_skinned and len(part_skinned) != len(part_names):
            raise AnimationError(
                f"{where}: {len(part_skinned)} part_skinned flags for {len(part_names)} parts"
            )
        attrs: dict[str, NDArray[Any]] = {}
        for key, value in dict(self.attributes).items():
            a = np.asarray(value)
            if a.shape[:1] != (n,):
                raise AnimationError(
                    f"{where}: vertex attribute {key!r} has {a.shape[:1]} rows, expected {n}"
                )
            attrs[key] = _frozen(a)
        cameras: dict[str, Camera] = {}
        for key, cam in dict(self.cameras).items():
            if not isinstance(key, str) or not key:
                raise AnimationError(f"{where}: camera names must be non-empty strings")
            if not isinstance(cam, Camera):
                raise AnimationError(f"{where}: camera {key!r} is not a Camera")
            if cam.n_frames != T:
                raise AnimationError(
                    f"{where}: camera {key!r} has {cam.n_frames} frames, mesh has {T}"
                )
            cameras[key] = cam
        object.__setattr__(self, "X", _frozen(X))
        object.__setattr__(self, "F", _frozen(F))
        object.__setattr__(self, "fps", float(self.fps))
        object.__setattr__(self, "times", _frozen(times))
        object.__setattr__(self, "rest", _frozen(rest))
        object.__setattr__(self, "part_ids", _frozen(part_ids))
        object.__setattr__(self, "part_names", tuple(part_names))
        object.__setattr__(self, "part_skinned", part_skinned)
        object.__setattr__(self, "attributes", MappingProxyType(attrs))
        object.__setattr__(self, "cameras", MappingProxyType(cameras))

    @property
    def n_frames(self) -> int:
        return int(self.X.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.X.shape[1])

    @property
    def n_faces(self) -> int:
        return int(self.F.shape[0])

    @property
    def n_bones(self) -> int:
        return 0 if self.skeleton is None else self.skeleton.n_bones
