"""The part structure of an input: which mesh parts are skinned, which hang rigidly from a
bone, which move on their own (``smear info`` prints it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smear import AnimatedMesh


@dataclass(frozen=True)
class PartInfo:
    """One mesh part.

    Attributes
    ----------
    name : str
    vertices : int
    kind : {"skinned", "rigid", "unbound", "object"}
        ``skinned``: a skin binds it in the source (a glTF skinned primitive), or, where
        the source does not say, its vertices blend several bones; ``rigid``: every vertex
        follows one bone with weight 1 and the source attaches it to that bone or a node
        below it (a prop hanging from the bone: it smears with that body part);
        ``unbound``: no bone influences it (it gets no weight from a skeleton);
        ``object``: the input has no skeleton. A skinned part whose vertices all follow one
        bone (the Knight's head) moves like a rigid one; :func:`format_parts` says so.
    bones : tuple of str
        The bones influencing the part (most influential first, at most 4 shown).
    """

    name: str
    vertices: int
    kind: str
    bones: tuple[str, ...]


def part_structure(anim: AnimatedMesh) -> list[PartInfo]:
    """One :class:`PartInfo` per mesh part of ``anim`` (vectorized over vertices)."""
    n = anim.n_vertices
    ids = np.zeros(n, np.int64) if anim.part_ids is None else np.asarray(anim.part_ids, np.int64)
    names = list(anim.part_names) or ["mesh"]
    P = max(len(names), int(ids.max()) + 1 if n else 0)
    counts = np.bincount(ids, minlength=P)
    if anim.skin is None or anim.skeleton is None:
        return [PartInfo(_name(names, p), int(counts[p]), "object", ()) for p in range(P)]
    idx, w = anim.skin.indices, anim.skin.weights
    B = anim.skeleton.n_bones
    nz = w > 0
    # influence of each bone on each part: sum of weights, (P, B)
    infl = np.zeros((P, B))
    np.add.at(infl, (np.broadcast_to(ids[:, None], idx.shape)[nz], idx[nz]), w[nz])
    single = nz.sum(axis=1) == 1
    skinned = anim.part_skinned  # empty: the source does not say
    out = []
    for p in range(P):  # a loop over parts (tens), each vectorized over its vertices
        mine = ids == p
        bones = np.flatnonzero(infl[p] > 0)
        order = bones[np.argsort(-infl[p, bones], kind="stable")]
        shown = tuple(anim.skeleton.joint_names[b] for b in order[:4])
        if order.size == 0:
            kind = "unbound"
        elif p < len(skinned) and skinned[p]:
            kind = "skinned"
        elif order.size == 1 and bool(single[mine].all()):
            kind = "rigid"
        else:
            kind = "skinned"
        out.append(PartInfo(_name(names, p), int(counts[p]), kind, shown))
    return out


def _name(names: list[str], p: int) -> str:
    return names[p] if p < len(names) else f"part{p}"


def format_parts(parts: list[PartInfo]) -> list[str]:
    """Lines for ``smear info``: one per part."""
    lines = []
    for i, p in enumerate(parts):
        if p.kind == "rigid":
            what = f"rigid on bone {p.bones[0]}"
        elif p.kind == "skinned" and len(p.bones) == 1:
            what = f"skinned, every vertex on bone {p.bones[0]}"
        elif p.kind == "skinned":
            more = "" if len(p.bones) < 4 else ", ..."
            what = f"skinned ({', '.join(p.bones)}{more})"
        else:
            what = p.kind
        lines.append(f"  [{i:3d}] {p.name}  {p.vertices} vertices, {what}")
    return lines
