"""Per-vertex sums of (vertex, bone) pair values (smear/weights.py's VertexSums): the very
numbers of ``np.add.reduceat`` over the pairs sorted by vertex, which the pair paths of
both weight methods used before."""

from __future__ import annotations

import numpy as np
import pytest

from smear.weights import VertexSums


@pytest.mark.parametrize("most", [1, 4, 8, 12])
def test_vertex_sums_are_reduceat_over_pairs_in_vertex_order(most: int) -> None:
    # pairs sorted by bone, each vertex with 1..most of them (over 8: reduceat itself)
    rng = np.random.default_rng(most)
    n = 300
    per_vertex = rng.integers(1, most + 1, size=n)
    per_vertex[rng.random(n) < 0.1] = 0  # vertices without pairs
    vertices = np.repeat(np.arange(n), per_vertex)
    bones = np.concatenate([rng.permutation(20)[:k] for k in per_vertex])
    order = np.lexsort((vertices, bones))
    vertices = vertices[order]
    D = rng.normal(size=(5, vertices.size)) * 10.0 ** rng.integers(-3, 4, size=vertices.size)
    for pairs in (None, np.flatnonzero(rng.random(vertices.size) < 0.6)):
        sums = VertexSums(vertices, pairs)
        chosen = np.arange(vertices.size) if pairs is None else pairs
        vorder = chosen[np.argsort(vertices[chosen], kind="stable")]
        start = np.flatnonzero(np.r_[True, vertices[vorder][1:] != vertices[vorder][:-1]])
        np.testing.assert_array_equal(sums.owners, vertices[vorder][start])
        ref = np.add.reduceat(np.take(D, vorder, axis=1), start, axis=1)
        np.testing.assert_array_equal(sums(D), ref)


def test_vertex_sums_without_pairs() -> None:
    sums = VertexSums(np.zeros(0, dtype=np.int64))
    assert sums.owners.size == 0
    assert sums(np.zeros((3, 0))).shape == (3, 0)
