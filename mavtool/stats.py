"""Summary statistics of a 1-D sample, by name (the keys of the JSON documents)."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
import numpy.typing as npt

_STATS: dict[str, Callable[[np.ndarray], float]] = {
    "n": lambda x: float(x.size),
    "mean": lambda x: float(x.mean()),
    "median": lambda x: float(np.median(x)),
    "rmse": lambda x: float(np.sqrt(np.mean(x**2))),
    "std": lambda x: float(x.std()),
    "p75": lambda x: float(np.percentile(x, 75)),
    "p95": lambda x: float(np.percentile(x, 95)),
    "max": lambda x: float(x.max()),
}

#: the names :func:`summary` knows
STAT_NAMES = tuple(_STATS)


def summary(x: npt.ArrayLike, names: Iterable[str], *, empty: float | None = float("nan")) -> dict[str, float | None]:
    """``{name: statistic}`` of the sample ``x`` in the order of ``names``.

    ``std`` is the population std (ddof 0), percentiles interpolate linearly (numpy's default).
    An empty sample gives ``empty`` for every name except ``n`` (0).
    """
    a = np.asarray(x, dtype=np.float64).ravel()
    out: dict[str, float | None] = {}
    for name in names:
        if name not in _STATS:
            raise KeyError(f"unknown statistic {name!r} (known: {', '.join(STAT_NAMES)})")
        out[name] = 0.0 if name == "n" and a.size == 0 else (_STATS[name](a) if a.size else empty)
    return out
