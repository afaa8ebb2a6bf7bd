"""Temporally coherent VPLs (incremental instant radiosity, Laine et al. 2007) for a stream's frames.

A request without history draws a fresh VPL set from each frame's RSM (renderer/passes/vpl.py), so a
small light move re-places every VPL: the indirect light flickers and every ISM is splatted again. A
:class:`CoherentVpls` set belongs to one stream (the renderer keeps one per history key) and persists
across its frames:

1. **Kept VPLs stay on their surface point**, with their normal, while the light moves.
2. **Flux from the RSM, conserved exactly.** Every lit RSM texel's flux is shared among the VPLs
   nearest to the surface point it sees (in position and normal: a texel on a wall goes to a wall's
   VPLs, not to the floor's next to it), with weights that fall smoothly to zero at the last of them,
   and a VPL carries the flux of its soft cell: the flux the lights deliver to its patch of surface,
   times the albedo. Each texel's weights sum to one, so the VPL flux sums to the RSM's reflected flux
   each frame. The cells are fixed on the surfaces and soft, so a light that moves changes each
   VPL's flux smoothly; a VPL whose patch falls into shadow or out of the cone fades to zero flux,
   and is retired then.
3. **A budget of replacements per frame, where the estimate is worst.** Dark VPLs, and VPLs whose
   cell holds under a quarter of the mean flux (too dense), make room for new ones placed in the
   cells holding the most flux (too sparse), at a texel drawn in proportion to flux there.
4. **Only new VPLs need ISMs.** The slots whose VPL changed are ``pending``: the ISM splat and
   pull-push redo only those tiles (a kept VPL's tile is bit-identical to a fresh splat of it).
5. **A texel's nearest VPLs are kept while they provably hold** (renderer/core/nearest.py): a texel
   sees nearly the same surface point from frame to frame, so it asks the k-d tree only when its last
   answer may have changed.

The random numbers come from the seed and the frame count, so the same sequence of controls gives
the same frames. Later bounce generations sit on cloud points fixed by the seed: they persist as
they are (their ISMs too); their flux follows from the first generation's each frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from renderer.core.nearest import Neighbours, Query, nearest_vpls
from renderer.lights import LightView

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
REPLACE_FRACTION = 1 / 32  # VPLs replaced per frame at most (dark ones first), at least one
DENSE_RATIO = 0.25  # a cell under this fraction of the mean flux is too dense: its VPL may move
SPARSE_RATIO = 2.0  # a cell over this multiple of the mean flux is too sparse: it gets a new VPL
STALE_FRACTION = 0.25  # with more dark VPLs than this (a light moved far since), the set starts afresh
NORMAL_WEIGHT = 0.05  # of the scene diagonal: how far a texel is from a VPL whose normal differs by 1
CELL_NEIGHBOURS = 5  # a texel's flux is shared among its nearest VPLs but the last of these
CELL_BLOCK = 2  # texels a side of the blocks the cells are made of ...
CELL_BLOCK_TEXELS_PER_VPL = 1024  # ... where the RSM has this many texels per VPL (previews: 64 VPLs)
FADE_FRAMES = 8  # a new VPL's cell grows to its full size over this many frames (no sudden light)
FLUX_EASING = 0.5  # how far a kept VPL's flux moves toward this frame's each frame (1: at once)
FADE_START = 4.0  # a new VPL's distances count this many times over in its first frame
ADOPT_FRAMES = 8  # a drag's first frames go from the fresh set's flux to the cells' over this many


def history_identity(request: Any) -> tuple[Any, ...]:
    """What a persisting set is of: a request that differs in any of these starts a new one."""
    return (request.scene, request.vpl_count, request.seed, request.rsm_size, request.light_view_count,
            request.vpl_sampling)


@dataclass
class RsmTiles:
    """One frame's RSM as per-view arrays, (V, S, S, 3) float64 with row 0 at the bottom (GL texel rows)."""

    position: np.ndarray
    normal: np.ndarray
    flux: np.ndarray
    views: Sequence[LightView]

    @classmethod
    def from_atlas(cls, position: np.ndarray, normal: np.ndarray, flux: np.ndarray, views: Sequence[LightView],
                   size: int, tiles_per_row: int) -> RsmTiles:
        """Cut the atlases ((H, W, 4) float32, GL rows) into the views' tiles, row by row."""
        def tiles(atlas: np.ndarray) -> np.ndarray:
            return np.stack([atlas[(v // tiles_per_row) * size:(v // tiles_per_row + 1) * size,
                                   (v % tiles_per_row) * size:(v % tiles_per_row + 1) * size, :3]
                             for v in range(len(views))]).astype(np.float64)
        return cls(tiles(position), tiles(normal), tiles(flux), views)

    @property
    def luminance(self) -> np.ndarray:
        return self.flux @ LUMINANCE


@dataclass
class CoherentVpls:
    """The persisting first-generation VPL set of one stream (see the module docstring)."""

    vpl_count: int
    seed: int
    positions: np.ndarray = field(init=False)
    normals: np.ndarray = field(init=False)
    alive: np.ndarray = field(init=False)  # False: an empty slot
    age: np.ndarray = field(init=False)  # frames since each VPL was placed
    pending: set[int] = field(default_factory=set)  # slots whose ISM tile must be made again
    splatted: list[int] | None = None  # the tiles the last splat made (None: all), for the pull-push
    step: int = 0
    last: dict[str, int] = field(default_factory=dict)  # the last update's counts, for the bench
    records: np.ndarray | None = None  # the last frame's VPL records, and the lights they were made for
    lights_key: object = None
    view_key: object = None  # vpl_sampling "view": the camera the set was drawn toward (a move draws afresh)
    adopted_flux: np.ndarray | None = None  # the fresh set's own flux, blended out over ADOPT_FRAMES frames
    adopted_offset: np.ndarray | None = None  # its difference from the cells' flux, taken at adoption
    since_adopted: int = 0
    previous_flux: np.ndarray | None = None  # the last frame's flux per VPL, eased (see _smoothed)
    neighbours: Neighbours | None = None  # the last answer of each texel's nearest VPLs
    changed: np.ndarray = field(init=False)  # slots whose VPL moved, left or came since that answer
    asked: int = 0  # texels this update asked the k-d tree for (the others kept their answer)

    def __post_init__(self) -> None:
        self.positions = np.zeros((self.vpl_count, 3))
        self.normals = np.zeros((self.vpl_count, 3))
        self.alive = np.zeros(self.vpl_count, dtype=bool)
        self.age = np.zeros(self.vpl_count, dtype=np.int64)
        self.changed = np.zeros(self.vpl_count, dtype=bool)

    def adopt(self, records: np.ndarray, rsm: RsmTiles | None = None, diagonal: float = 0.0) -> None:
        """Start from a fresh set, (vpl_count, 12) float32 records as the VPL pass drew them: the
        first frame of a history is the frame a request without history gives. With the frame's `rsm`,
        the cells' flux of the same VPLs too, so the next frames blend from the one to the other while
        following the light from the first update on (_blend_from_adopted)."""
        self.alive = (records[:, 3] > 0) & np.isfinite(records).all(axis=1)
        self.positions = records[:, 0:3].astype(np.float64)
        self.normals = records[:, 4:7].astype(np.float64)
        self.age = np.full(self.vpl_count, FADE_FRAMES, dtype=np.int64)  # nothing to fade in against
        self.pending = set(range(self.vpl_count))
        self.neighbours = None
        self.records = records.copy()
        self.adopted_flux = np.where(self.alive[:, None], records[:, 8:11], 0.0).astype(np.float64)
        self.adopted_offset = None
        self.previous_flux = None  # a fresh start eases from nothing of the set before
        self.since_adopted = 0
        if rsm is not None and self.alive.any():
            texels = _lit_texels(rsm, NORMAL_WEIGHT * diagonal, self.vpl_count)
            if len(texels.flux):
                cells = self._cells(texels).sum(texels.flux, self.vpl_count)
                self.adopted_offset = self._offset_from(cells)
                if self.adopted_offset is not None:
                    self.previous_flux = cells
        self.last = {"kept": 0, "changed": self.vpl_count, "empty": int((~self.alive).sum())}

    def update(self, rsm: RsmTiles, diagonal: float) -> np.ndarray | None:
        """Keep, retire and add VPLs against this frame's RSM; (vpl_count, 12) float32 VPL records
        {position (w = 1 for a VPL), normal, flux (W)}, as the VPL pass writes them. None: the set has
        no VPL yet, or so many went dark (the light moved far since) that it starts afresh (adopt)."""
        rng = np.random.default_rng([self.seed, self.step])
        self.step += 1
        self.asked = 0
        old_alive, old_positions, old_normals = self.alive.copy(), self.positions.copy(), self.normals.copy()
        texels = _lit_texels(rsm, NORMAL_WEIGHT * diagonal, self.vpl_count)
        if not self.alive.any():
            return None
        cells: _Cells | None = None
        if len(texels.flux) == 0:
            self.alive[:] = False
            self.neighbours = None
        else:
            cells = self._cells(texels)
            cell = cells.sum(texels.luminance, self.vpl_count)
            if (self.alive & (cell <= 0.0)).sum() > STALE_FRACTION * self.vpl_count:
                return None
            self._replace(texels, cells.nearest, cell, rng)
        moved = ((self.alive != old_alive) | np.any(self.positions != old_positions, axis=1)
                 | np.any(self.normals != old_normals, axis=1))
        self.changed |= moved
        self.pending |= set(np.flatnonzero(moved).tolist())
        self.age = np.where(moved, 0, self.age + 1)
        if len(texels.flux) and moved.any():
            cells = self._cells(texels)
        flux = np.zeros((self.vpl_count, 3)) if cells is None else cells.sum(texels.flux, self.vpl_count)
        self.last = {"kept": int((old_alive & ~moved).sum()), "changed": int(moved.sum()),
                     "empty": int((~self.alive).sum()), "texels": len(texels.flux), "asked": self.asked}
        self.records = self._records(self._blend_from_adopted(self._smoothed(flux, moved), moved))
        return self.records

    def _smoothed(self, flux: np.ndarray, moved: np.ndarray) -> np.ndarray:
        """Each kept VPL's flux eased toward this frame's (FLUX_EASING of the way), so a VPL near a wall
        does not make the image's mean jump when its cell gains or loses a few texels; moved VPLs take
        theirs at once. Rescaled to the frame's total per channel: the flux is still conserved."""
        previous, self.previous_flux = self.previous_flux, flux
        if previous is None or FLUX_EASING >= 1.0:
            return flux
        eased = np.where(moved[:, None], flux, FLUX_EASING * flux + (1.0 - FLUX_EASING) * previous)
        total, eased_total = flux.sum(axis=0), eased.sum(axis=0)
        if not np.all(eased_total > 0):
            return flux
        self.previous_flux = eased * (total / eased_total)
        return self.previous_flux

    def _blend_from_adopted(self, flux: np.ndarray, moved: np.ndarray) -> np.ndarray:
        """The cells' flux, with the adopted fresh set's difference from it blended out over ADOPT_FRAMES
        frames: the two estimates' images differ by a few percent (Sibenik: 1.5% at 1024 VPLs, 4% at 256),
        so a drag's first frames must not jump from one to the other. The difference is taken once, at
        adoption, and fades along a smoothstep (the mean bends smoothly at both ends; a linear ramp
        kinked it by 1/8 of the difference at its start: 0.7% on the box's path) while the cells' flux
        follows the light: blending toward the frozen strata flux instead held the first frame's light
        for the whole blend, so a longer, smoother blend drifted (Sibenik's error 0.63 -> 0.71-0.75).
        Clamped at zero and rescaled to the frame's total, so the blend conserves the flux too."""
        if self.adopted_flux is None:
            return flux
        total = flux.sum(axis=0)
        if self.adopted_offset is None:  # adopted without the RSM: the difference at the first update
            self.adopted_offset = self._offset_from(flux)
            if self.adopted_offset is None:
                self.adopted_flux = None
                return flux
        self.adopted_offset[moved] = 0.0
        self.since_adopted += 1
        ramp = min(1.0, self.since_adopted / ADOPT_FRAMES)
        weight = ramp * ramp * (3.0 - 2.0 * ramp)
        blended = np.maximum(flux + (1.0 - weight) * self.adopted_offset, 0.0)
        sums = blended.sum(axis=0)
        if ramp >= 1.0 or not np.all(sums > 0):
            self.adopted_flux = self.adopted_offset = None
            return flux
        return blended * (total / sums)

    def _offset_from(self, cells: np.ndarray) -> np.ndarray | None:
        """The adopted flux, rescaled to the cells' total, minus the cells' (None: nothing adopted is lit)."""
        assert self.adopted_flux is not None
        kept = self.adopted_flux.sum(axis=0)
        if not np.all(kept > 0):
            return None
        return self.adopted_flux * (cells.sum(axis=0) / kept) - cells

    def take_pending(self) -> list[int]:
        """The slots to splat again, in order, and none pending after."""
        pending, self.pending = sorted(self.pending), set()
        return pending

    def _replace(self, texels: _Texels, labels: np.ndarray, cell: np.ndarray, rng: np.random.Generator) -> None:
        """Within the budget: fill empty slots and move dark or too-dense VPLs into the cells that hold
        the most flux (too sparse first). `labels`: each lit texel's nearest slot; `cell`: each slot's
        luminance."""
        mean = texels.luminance.sum() / self.vpl_count
        budget = max(1, math.ceil(REPLACE_FRACTION * self.vpl_count))
        free = list(np.flatnonzero(~self.alive))
        by_flux = [int(i) for i in np.argsort(-cell, kind="stable") if self.alive[i]]
        sparse = [i for i in by_flux if cell[i] > SPARSE_RATIO * mean]
        dark = [int(i) for i in np.argsort(cell, kind="stable") if self.alive[i] and cell[i] <= 0.0]
        dense = [int(i) for i in np.argsort(cell, kind="stable")
                 if self.alive[i] and self.age[i] >= FADE_FRAMES and 0.0 < cell[i] < DENSE_RATIO * mean]
        # Empty slots and dark VPLs always go where the flux is; too-dense ones only into too-sparse cells,
        # and not while the adopted set's flux blends out: a dense VPL still carries its stratum's full
        # share then, and moving it would drop that share at once (the box's mean kinked 0.7%).
        slots = (free + dark)[:budget]
        if self.adopted_flux is None:
            slots += dense[:max(0, min(budget - len(slots), len(sparse) - len(slots)))]
        if not slots:
            return
        self.alive[slots] = False
        targets = [i for i in by_flux if i not in slots][:len(slots)]
        weights = [np.where(labels == i, texels.luminance, 0.0) for i in targets]
        self._place(np.array(slots[:len(targets)], dtype=np.int64), texels, rng, weights=weights)

    # -- cells ----------------------------------------------------------------------------------------
    def _features(self, slots: np.ndarray, weight: float) -> np.ndarray:
        return features(self.positions[slots], self.normals[slots], weight)

    def _cells(self, texels: _Texels) -> _Cells:
        """Each lit texel's share of the live VPLs nearest to its surface point (in position and normal):
        its CELL_NEIGHBOURS nearest with weights (1 - d / d_last)^2, the last neighbour's weight zero, so a
        texel's flux moves between cells gradually as the texel slides (a hard partition would flip it).
        Arrays are (k, T), a row per rank (renderer/core/nearest.py)."""
        k = min(CELL_NEIGHBOURS, int(self.alive.sum()))
        query = texels.query
        distances, nearest, self.neighbours, asked = nearest_vpls(
            query, self._features(np.arange(self.vpl_count), query.normal_weight), self.alive, self.changed, k,
            self.neighbours)
        self.changed[:] = False
        self.asked += asked
        if k == 1:
            return _Cells(nearest, np.ones_like(distances))
        # A new VPL counts as farther while it fades in, so its cell grows over FADE_FRAMES frames.
        young = np.clip(1.0 - self.age / FADE_FRAMES, 0.0, 1.0)
        scaled = distances * (1.0 + (FADE_START - 1.0) * young[nearest])
        weights = np.square(np.clip(1.0 - scaled / np.maximum(distances[-1], 1e-30), 0.0, 1.0))
        weights[:, distances[-1] <= 0.0] = 0.0
        weights[0] = np.where(weights.sum(axis=0) > 0, weights[0], 1.0)  # coincident points: the nearest
        return _Cells(nearest, weights / weights.sum(axis=0))

    def _records(self, flux: np.ndarray) -> np.ndarray:
        records = np.zeros((self.vpl_count, 12), dtype=np.float32)
        records[:, 6] = 1.0  # an empty slot's normal: +z, as the VPL pass writes it
        records[self.alive, 0:3] = self.positions[self.alive]
        records[self.alive, 3] = 1.0
        records[self.alive, 4:7] = self.normals[self.alive]
        records[:, 8:11] = flux
        return records

    # -- placing new VPLs ---------------------------------------------------------------------------
    def _place(self, slots: np.ndarray, texels: _Texels, rng: np.random.Generator,
               weights: list[np.ndarray]) -> None:
        """Put new VPLs into `slots` on lit texels, one per weighting (a cell's luminance) at a texel
        drawn in proportion to it."""
        chosen = np.array([np.searchsorted(np.cumsum(w), rng.random() * w.sum(), side="right") for w in weights],
                          dtype=np.int64)
        chosen = np.minimum(chosen, len(texels.flux) - 1)
        self.alive[slots] = True
        self.positions[slots] = texels.anchor_position[chosen]
        normals = texels.anchor_normal[chosen]
        self.normals[slots] = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)


@dataclass(frozen=True)
class _Cells:
    """(K, T) slots and weights (columns summing to 1) of each lit texel's flux among the VPLs."""

    slots: np.ndarray
    weights: np.ndarray

    @property
    def nearest(self) -> np.ndarray:
        return self.slots[0]

    def sum(self, values: np.ndarray, count: int) -> np.ndarray:
        """(T,) or (T, C) per-texel values summed into (count,) or (count, C) per-slot values."""
        if values.ndim == 1:
            return np.bincount(self.slots.ravel(), weights=(self.weights * values).ravel(), minlength=count)
        return np.stack([self.sum(values[:, c], count) for c in range(values.shape[1])], axis=1)


@dataclass(frozen=True)
class _Texels:
    """The lit texels of every view, flattened: (T, 3) position, normal and flux, (T,) luminance, and
    the nearest-VPL query of their cells (the points they are made in, the texels' ids)."""

    position: np.ndarray
    normal: np.ndarray
    flux: np.ndarray
    luminance: np.ndarray
    query: Query
    anchor_position: np.ndarray  # where a new VPL in that block goes: a texel's own surface point
    anchor_normal: np.ndarray


def features(position: np.ndarray, normal: np.ndarray, normal_weight: float) -> np.ndarray:
    """(N, 6) points the cells are made in: position, and the normal times `normal_weight` metres."""
    return np.c_[position, normal_weight * normal]


def _lit_texels(rsm: RsmTiles, normal_weight: float, vpl_count: int) -> _Texels:
    """The lit texels, in CELL_BLOCK x CELL_BLOCK blocks where there are many texels per VPL: each
    block's flux summed (every texel's flux is still counted once) at the flux-weighted mean of its
    position and normal, a quarter of the nearest-VPL queries. Measured: a finer grain flickers less
    (Cornell 256x256, 1024 VPLs: 0.009 with every texel, 0.020 in blocks), so only few VPLs get blocks,
    whose cells are wide (a 256² RSM with up to 64 VPLs; a stream preview's 128² RSM has none)."""
    flux, position, normal = rsm.flux, rsm.position, rsm.normal
    views, size = flux.shape[:2]
    block = CELL_BLOCK if views * size * size >= CELL_BLOCK_TEXELS_PER_VPL * vpl_count else 1
    luminance = flux @ LUMINANCE
    if block > 1:
        # Strided views of each block's texels, in row order: summed one after the other (no copies of
        # the full-resolution arrays, the same sums as over a (block x block) axis).
        corners = [(slice(None), slice(dy, None, block), slice(dx, None, block))
                   for dy in range(block) for dx in range(block)]

        def summed(a: np.ndarray) -> np.ndarray:
            total = a[corners[0]] + a[corners[1]]
            for corner in corners[2:]:
                total += a[corner]
            return total
        weight = luminance[..., None]
        block_flux = summed(flux)
        block_luminance = block_flux @ LUMINANCE
        lit = block_luminance > 0
        # New VPLs go on a real surface point: each lit block's brightest texel (the first of equals).
        brightest = np.stack([luminance[corner][lit] for corner in corners], axis=1).argmax(axis=1)
        v, by, bx = np.nonzero(lit)
        ty, tx = by * block + brightest // block, bx * block + brightest % block
        anchor_position, anchor_normal = position[v, ty, tx], normal[v, ty, tx]
        block_position = summed(position * weight)[lit] / np.maximum(summed(weight)[lit], 1e-300)
        block_normal = summed(normal * weight)[lit]
        block_normal /= np.maximum(np.linalg.norm(block_normal, axis=-1, keepdims=True), 1e-300)
        query = Query(features(block_position, block_normal, normal_weight),
                      np.ravel_multi_index((v, by, bx), lit.shape), lit.shape, normal_weight)
        return _Texels(block_position, block_normal, block_flux[lit], block_luminance[lit], query, anchor_position,
                       anchor_normal)
    lit = luminance > 0
    position, normal = position[lit], normal[lit]
    query = Query(features(position, normal, normal_weight), np.flatnonzero(lit), lit.shape, normal_weight)
    return _Texels(position, normal, flux[lit], luminance[lit], query, position, normal)
