"""The observations of the features in the MSCKF's sliding window, as dense arrays.

Row f is a feature (``ids[f]``, increasing: the front end never reuses an id and new ones are
larger), column k a clone of the window (oldest first). ``z[f, k]`` holds the undistorted
normalised stereo observation ``(u1, v1, u2, v2)`` of feature f by clone k where ``seen[f, k]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray


@dataclass
class FeatureTable:
    """Mutable window of observations (see the module docstring)."""

    ids: NDArray[np.int64]
    z: FloatArray
    seen: NDArray[np.bool_]

    @classmethod
    def empty(cls, clones: int = 0) -> FeatureTable:
        return cls(np.zeros(0, np.int64), np.zeros((0, clones, 4)), np.zeros((0, clones), bool))

    @property
    def clones(self) -> int:
        return int(self.seen.shape[1])

    def counts(self) -> NDArray[np.int64]:
        """(F,) number of clones that saw each feature."""
        return self.seen.sum(axis=1).astype(np.int64)

    def add_frame(self, ids: NDArray[np.int64], xy_left: FloatArray, xy_right: FloatArray) -> NDArray[np.bool_]:
        """Append a clone column with the observations of ``ids`` (n,), new ids as new rows.

        Returns the (F,) mask of rows observed in the new column.
        """
        ids = np.asarray(ids, np.int64)
        obs = np.concatenate([np.asarray(xy_left, np.float64), np.asarray(xy_right, np.float64)], axis=1)
        known = np.isin(ids, self.ids)
        new = ids[~known]
        if new.size and self.ids.size and new.min() <= self.ids.max():
            order = np.argsort(np.concatenate([self.ids, new]), kind="stable")
        else:
            order = None
        K = self.seen.shape[1]
        self.ids = np.concatenate([self.ids, new])
        self.z = np.concatenate([self.z, np.zeros((new.size, K, 4))], axis=0)
        self.seen = np.concatenate([self.seen, np.zeros((new.size, K), bool)], axis=0)
        if order is not None:
            self.ids, self.z, self.seen = self.ids[order], self.z[order], self.seen[order]
        rows = np.searchsorted(self.ids, ids)
        col_z = np.zeros((self.ids.size, 1, 4))
        col_seen = np.zeros((self.ids.size, 1), bool)
        col_z[rows, 0] = obs
        col_seen[rows, 0] = True
        self.z = np.concatenate([self.z, col_z], axis=1)
        self.seen = np.concatenate([self.seen, col_seen], axis=1)
        return col_seen[:, 0]

    def drop_rows(self, rows: NDArray[np.bool_]) -> None:
        """Forget the features where ``rows`` (F,) is True."""
        keep = ~np.asarray(rows, bool)
        self.ids, self.z, self.seen = self.ids[keep], self.z[keep], self.seen[keep]

    def clear_rows(self, rows: NDArray[np.bool_]) -> None:
        """Forget the observations of the features where ``rows`` is True (their tracks restart)."""
        self.seen[np.asarray(rows, bool)] = False

    def drop_clone(self, k: int) -> None:
        """Remove clone column ``k`` (its observations go with it)."""
        self.z = np.delete(self.z, k, axis=1)
        self.seen = np.delete(self.seen, k, axis=1)
