"""The SOM's lattice: a rectangular grid of nodes in any number of dimensions.

Node j sits at the integer lattice position r^j (row-major order of the
flat node index, as NumPy's ``unravel_index``). The neighbourhood of
equation 6, h^ij = exp(-‖r^i - r^j‖² / 2σ²), is separable: a product of one
Gaussian per lattice axis, which is what makes training fast on a lattice
of any dimension.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks


class Lattice:
    """A lattice of ``shape`` nodes, e.g. ``(60, 60)`` or ``(8, 8, 8)``."""

    def __init__(self, shape: Sequence[int]) -> None:
        if isinstance(shape, int | np.integer) or not len(shape):
            raise ValueError(f"a lattice shape is a sequence of sides, got {shape!r}")
        sides = tuple(checks.integer("lattice side", side, least=1) for side in shape)
        if int(np.prod(sides)) < 2:
            raise ValueError(f"a map needs at least 2 nodes, got {' x '.join(map(str, sides))}")
        self.shape = sides

    def __repr__(self) -> str:
        return f"Lattice({self.shape})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Lattice) and other.shape == self.shape

    def __hash__(self) -> int:
        return hash(self.shape)

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def n_nodes(self) -> int:
        return int(np.prod(self.shape))

    @cached_property
    def positions(self) -> NDArray[np.int64]:
        """r^j of every node, ``(n_nodes, ndim)``."""
        return self.position(np.arange(self.n_nodes))

    def position(self, node: ArrayLike) -> NDArray[np.int64]:
        """Lattice positions of flat node indices, ``(..., ndim)``."""
        index = np.asarray(node)
        if index.size and (index.min() < 0 or index.max() >= self.n_nodes):
            raise ValueError(f"node indices must lie in 0 .. {self.n_nodes - 1}")
        return np.stack(np.unravel_index(index, self.shape), axis=-1)

    def offsets(self, diagonal: bool = False) -> list[tuple[int, ...]]:
        """One of each pair of opposite neighbour offsets: the axes' unit steps, then
        (``diagonal``) the other steps of at most one node along every axis."""
        units = [tuple(int(a == b) for b in range(self.ndim)) for a in range(self.ndim)]
        if not diagonal:
            return units
        others = [
            step
            for step in itertools.product((1, 0, -1), repeat=self.ndim)
            if sum(map(abs, step)) > 1 and step[next(i for i, s in enumerate(step) if s)] > 0
        ]
        return units + others

    @staticmethod
    def pair_slices(shape: Sequence[int], step: Sequence[int]) -> tuple[tuple, tuple]:
        """Index slices ``here``, ``there`` such that ``a[there]`` is ``a[here]``'s neighbour
        ``step`` away, for every pair of nodes that both lie on the lattice."""
        here = tuple(slice(max(0, -s), n - max(0, s)) for n, s in zip(shape, step, strict=True))
        there = tuple(slice(max(0, s), n - max(0, -s)) for n, s in zip(shape, step, strict=True))
        return here, there

    def neighbours(self, node: int, diagonal: bool = False) -> list[int]:
        """Flat indices of the lattice neighbours of ``node``."""
        r = self.position(node)
        found = []
        for step in self.offsets(diagonal):
            for sign in (1, -1):
                q = r + sign * np.asarray(step)
                if np.all((q >= 0) & (q < self.shape)):
                    found.append(int(np.ravel_multi_index(tuple(q), self.shape)))
        return sorted(found)

    def adjacent(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.bool_]:
        """Whether nodes a and b are the same or neighbours, diagonals included
        (Chebyshev distance at most 1)."""
        return np.abs(self.position(a) - self.position(b)).max(axis=-1) <= 1

    def gaussian(self, axis: int, sigma: float) -> NDArray[np.float64]:
        """H_ab = exp(-(a - b)² / 2σ²) along one axis: equation 6's factor for that axis."""
        a = np.arange(self.shape[axis], dtype=float)
        return np.exp(-((a[:, None] - a[None, :]) ** 2) / (2.0 * sigma * sigma))

    def neighbourhood(self, winner: int, sigma: float) -> NDArray[np.float64]:
        """h^ij of equation 6 for every node j, winner i, ``(n_nodes,)``."""
        squared = np.sum((self.positions - self.position(winner)) ** 2, axis=1)
        return np.exp(-squared / (2.0 * sigma * sigma))

    def smooth(self, values: NDArray, sigma: float) -> NDArray[np.float64]:
        """Σ_i h^ij values_i for every node j: ``values`` ``(*shape, ...)`` smoothed by the
        separable Gaussian of equation 6, one axis after another."""
        out = np.asarray(values, dtype=float)
        for axis in range(self.ndim):
            out = np.moveaxis(
                np.tensordot(self.gaussian(axis, sigma), out, axes=([1], [axis])), 0, axis
            )
        return out

    def unit_positions(self) -> NDArray[np.float64]:
        """Node positions scaled so that every side spans [0, 1], ``(n_nodes, ndim)``."""
        sides = np.maximum(np.array(self.shape) - 1, 1)
        return self.positions / sides
