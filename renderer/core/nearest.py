"""Each lit RSM texel's nearest VPLs, frame after frame, for the persisting set's cells
(renderer/core/coherence.py): a k-d tree's answer, kept from the last frame where it provably holds.

A texel sees nearly the same surface point from frame to frame, and most VPLs stay where they are, so
asking the tree for every texel every frame (30-40 ms of a Sibenik light-drag frame at 1024 VPLs on
llvmpipe) mostly repeats the last answer. :class:`Neighbours` keeps each texel's k nearest slots and
a lower bound on the distance of every other VPL (the tree's (k + 1)-th distance when it was asked).
If the texel's point moved by delta since, none of its k VPLs moved or left, and all k are nearer
than that bound less delta (the triangle inequality) and than every VPL placed since, they are still
the k nearest: the answer is the tree's, and only the other texels ask it.

Arrays are (k, T), a row per rank: numpy reduces across rows far faster than along rows of five.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

REUSE = True  # keep answers while they provably hold (False: ask the tree for every texel)


@dataclass(frozen=True)
class Neighbours:
    """The last answer: texel `ids` (ascending, their index in `grid`), the points they saw
    (`features`, (D, T)), their k nearest slots ((k, T), nearest first) and `outside`, (T,) a lower
    bound on the distance of every other live VPL then."""

    ids: np.ndarray
    features: np.ndarray
    slots: np.ndarray
    outside: np.ndarray
    grid: tuple[int, ...]
    normal_weight: float

    def fits(self, grid: tuple[int, ...], normal_weight: float, k: int) -> bool:
        return len(self.ids) > 0 and self.slots.shape[0] == k and self.grid == grid \
            and self.normal_weight == normal_weight

    def rows(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows of `ids` that this answer holds a texel for, their rows here)."""
        at = np.minimum(np.searchsorted(self.ids, ids), len(self.ids) - 1)
        rows = np.flatnonzero(self.ids[at] == ids)
        return rows, at[rows]


@dataclass(frozen=True)
class Query:
    """One frame's texels: (T, D) `features` (the points their cells are made in: position, and the
    normal times `normal_weight` metres), (T,) ascending `ids`, each one's index in `grid` (the same
    texel or block every frame: (views, rows, columns))."""

    features: np.ndarray
    ids: np.ndarray
    grid: tuple[int, ...]
    normal_weight: float

    @cached_property
    def columns(self) -> np.ndarray:
        """(D, T) the features a row per dimension, made once: an update with replacements asks twice."""
        return np.ascontiguousarray(self.features.T)


def nearest_vpls(query: Query, vpl_features: np.ndarray, alive: np.ndarray, changed: np.ndarray, k: int,
                 last: Neighbours | None) -> tuple[np.ndarray, np.ndarray, Neighbours, int]:
    """(k, T) distances and slots of each texel's k nearest live VPLs (`vpl_features` (V, D) of every
    slot, `alive` (V,)), nearest first; the answer to keep; and how many texels asked the tree.
    `changed` (V,): the slots whose VPL moved, left or came since `last`."""
    count = len(query.ids)
    live = np.flatnonzero(alive)
    columns = query.columns
    distances, slots = np.empty((k, count)), np.empty((k, count), dtype=np.int64)
    outside = np.full(count, np.inf)  # no other live VPL is nearer than this
    ask = np.ones(count, dtype=bool)
    if REUSE and last is not None and last.fits(query.grid, query.normal_weight, k):
        rows, then_rows = last.rows(query.ids)
        if changed.any():  # an answer with a VPL that moved or left is asked again
            unmoved = ~changed[last.slots[:, then_rows]].any(axis=0)
            rows, then_rows = rows[unmoved], then_rows[unmoved]
        candidates = last.slots[:, then_rows]
        found, drift = np.zeros(candidates.shape), np.zeros(len(rows))
        for column, values, then in zip(columns, vpl_features.T, last.features, strict=True):
            now = column[rows]
            difference = values[candidates]  # (k, T, D) temporaries cost 4x this loop over D
            difference -= now
            found += np.square(difference, out=difference)
            now -= then[then_rows]
            drift += np.square(now, out=now)
        np.sqrt(found, out=found)
        bound = last.outside[then_rows] - np.sqrt(drift, out=drift)
        arrived = np.flatnonzero(changed & alive)
        if len(arrived):  # a VPL placed since is another VPL the answer must be nearer than
            bound = np.minimum(bound, nearest_distance(query.features[rows], vpl_features[arrived]))
        # Every answer checked is written, and those that do not hold are asked below (overwritten).
        unsorted = np.flatnonzero((found[1:] < found[:-1]).any(axis=0))  # few: the order rarely changes
        if len(unsorted):
            order = np.argsort(found[:, unsorted], axis=0, kind="stable")
            found[:, unsorted] = np.take_along_axis(found[:, unsorted], order, axis=0)
            candidates[:, unsorted] = np.take_along_axis(candidates[:, unsorted], order, axis=0)
        target = slice(None) if len(rows) == count else rows  # all rows: 0, 1, ..., count - 1
        distances[:, target], slots[:, target], outside[target] = found, candidates, bound
        # Held: the farthest of the k (the largest) is nearer than any other VPL can be. Written so that
        # a non-finite distance asks (the tree then refuses it) instead of being kept.
        ask[target] = ~(found[-1] < bound)
    asked = np.flatnonzero(ask)
    if len(asked):
        wanted = min(k + 1, len(live))
        tree_distances, tree_nearest = cKDTree(vpl_features[live]).query(
            query.features[asked], k=wanted, workers=-1)  # both cores: the GPU waits on this update
        tree_distances = tree_distances.reshape(len(asked), wanted).T
        tree_nearest = live[tree_nearest.reshape(len(asked), wanted).T]
        distances[:, asked], slots[:, asked] = tree_distances[:k], tree_nearest[:k]
        if wanted > k:
            outside[asked] = tree_distances[k]
    answer = Neighbours(query.ids, columns, slots, outside, query.grid, query.normal_weight)
    return distances, slots, answer, len(asked)


def nearest_distance(points: np.ndarray, others: np.ndarray) -> np.ndarray:
    """(N,) a lower bound on the distance from each of `points` (N, D) to the nearest of `others` (M, D):
    a k-d tree's, in O(N + M) memory (a dense N x M matrix of VPLs placed in a frame against every
    texel ran to gigabytes at 4096 VPLs and a 1024² RSM), less a relative 1e-12 for its rounding."""
    distance, _ = cKDTree(others).query(points, k=1, workers=-1)
    return distance * (1.0 - 1e-12)
