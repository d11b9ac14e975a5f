"""Summary statistics of an error series, with stable keys."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mavtool.geometry import FloatArray


@dataclass(frozen=True)
class Stats:
    """rmse, mean, median, std (population, ddof = 0), min, max and the sample count n."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    n: int

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


def summarize(errors: FloatArray) -> Stats:
    """Statistics of ``errors``; NaN statistics for an empty series."""
    e = np.asarray(errors, dtype=np.float64)
    if e.size == 0:
        nan = float("nan")
        return Stats(nan, nan, nan, nan, nan, nan, 0)
    return Stats(
        rmse=float(np.sqrt(np.mean(e * e))),
        mean=float(np.mean(e)),
        median=float(np.median(e)),
        std=float(np.std(e)),
        min=float(np.min(e)),
        max=float(np.max(e)),
        n=int(e.size),
    )
