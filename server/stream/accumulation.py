"""How far a still view has accumulated: the count both paths of the stream share.

A still view keeps adding samples until it has its target (the controls' ``max_samples``, or a
path-traced method's ``reference_spp``); any change restarts it, but for a display-only change (the
exposure, the tone map, the quality): the mean is linear, it is kept and shown again. The raster path
asks the render process for 1, 2, 4, ... samples (it keeps the running mean); the path-traced path
adds chunks of samples per pixel to a mean kept here (reference.py). Both count their samples here.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Accumulation:
    samples: int = 0  # in the last full-quality frame of the current view (0: none yet)
    delivered: int = 0  # in the last full-quality frame delivered
    redisplay: bool = False  # the next frame shows the kept mean again (a display-only change)
    generation: int = 0  # counts view changes: samples of an older view are not added
    held: bool = False  # stopped where it is (a cancel) until the next change

    def change(self, display_only: bool) -> None:
        """The controls changed: a display-only change shows the kept mean again, any other restarts."""
        self.held = False
        self.redisplay = display_only and self.samples > 0
        if not self.redisplay:
            self.samples = self.delivered = 0
            self.generation += 1

    def return_to(self, samples: int | None) -> None:
        """Back to a view delivered earlier with `samples` (None: the current one), held there until
        the next change: what comes back from the view left is not added."""
        if samples is not None:
            self.samples = self.delivered = samples
        self.generation += 1
        self.held = True

    def unfinished(self, target: int) -> bool:
        """A full-quality frame of the view exists and has fewer samples than `target` (and the
        accumulation is not held)."""
        return not self.held and 0 < self.samples < target

    def next_samples(self, max_samples: int) -> int:
        """The samples of the next raster frame, counted from now: 1, 2, 4, ... up to `max_samples`; a
        display change shows the kept mean again (at least the samples last delivered)."""
        self.samples = max(self.delivered, 1) if self.redisplay else min(max(1, 2 * self.samples), max_samples)
        return self.samples
