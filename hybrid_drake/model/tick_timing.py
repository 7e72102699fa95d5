"""Tick-time histograms kept in a block's Context (the `timing` of metrics.json): a fixed-size
count per bin, so recording allocates nothing that grows with the run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TickHistogram:
    """`bins` bins of `bin_us` microseconds; the last bin catches everything slower."""

    bin_us: float
    bins: int = 2000

    def empty(self) -> np.ndarray:
        return np.zeros(self.bins)

    def add(self, hist: np.ndarray, seconds: float) -> np.ndarray:
        """A copy of `hist` with one tick of `seconds` counted (the Context's value is never written)."""
        out = hist.copy()
        out[self.bin_of(seconds)] += 1
        return out

    def bin_of(self, seconds: float) -> int:
        """The bin that counts a tick of `seconds` (for histograms kept as discrete state, counted in place)."""
        return min(self.bins - 1, int(seconds * 1e6 / self.bin_us))

    def percentiles_ms(self, hist: np.ndarray, percentiles=(50.0, 99.0)) -> list[float | None]:
        """Percentiles of the tick time from the histogram (bin centres), ms; None before any tick."""
        total = hist.sum()
        if total == 0:
            return [None for _ in percentiles]
        cdf = np.cumsum(hist) / total
        return [float((np.searchsorted(cdf, p / 100.0) + 0.5) * self.bin_us * 1e-3) for p in percentiles]
