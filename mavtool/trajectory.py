"""The stamped trajectory: times, positions and orientations of one frame in another.

A :class:`Trajectory` holds ``T_W_X(t)``, the pose of a moving frame X in a fixed frame
W at each stamp. Stamps are float64 seconds (as TUM files and evo carry them; logs'
int64 nanosecond stamps are converted at the reader), positions metres, orientations
Hamilton quaternions (w, x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mavtool.geometry import FloatArray, matrix_to_quat_wxyz, quat_wxyz_to_matrix, se3


@dataclass(frozen=True)
class Trajectory:
    """Poses ``T_W_X`` at stamps ``t``.

    Attributes:
        t: (n,) stamps in seconds (float64). KITTI files without times get 0, 1, 2, ...
        p_W: (n, 3) positions of X in W, metres.
        q_W_X: (n, 4) orientations of X in W, quaternions (w, x, y, z).
        name: label for tables and plots.
        stamped: False for index-only trajectories (KITTI without a times file).
    """

    t: FloatArray
    p_W: FloatArray
    q_W_X: FloatArray
    name: str = ""
    stamped: bool = True
    _R: FloatArray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.t)
        if self.p_W.shape != (n, 3) or self.q_W_X.shape != (n, 4):
            raise ValueError(f"trajectory shapes disagree: t {self.t.shape}, p {self.p_W.shape}, q {self.q_W_X.shape}")

    @classmethod
    def from_matrices(cls, t: FloatArray, T_W_X: FloatArray, name: str = "", stamped: bool = True) -> Trajectory:
        """Build from (n, 4, 4) poses; keeps the exact rotation matrices for later use."""
        T_W_X = np.asarray(T_W_X, dtype=np.float64)
        R = T_W_X[:, :3, :3].copy()
        return cls(np.asarray(t, dtype=np.float64), T_W_X[:, :3, 3].copy(), matrix_to_quat_wxyz(R), name, stamped, R)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def R_W_X(self) -> FloatArray:
        """(n, 3, 3) rotation matrices."""
        if self._R is not None:
            return self._R
        R = quat_wxyz_to_matrix(self.q_W_X)
        object.__setattr__(self, "_R", R)
        return R

    @property
    def T_W_X(self) -> FloatArray:
        """(n, 4, 4) homogeneous poses."""
        return se3(self.R_W_X, self.p_W)

    def take(self, idx: np.ndarray) -> Trajectory:
        """The poses at integer indices (or a boolean mask) ``idx``."""
        R = None if self._R is None else self._R[idx]
        return Trajectory(self.t[idx], self.p_W[idx], self.q_W_X[idx], self.name, self.stamped, R)

    def with_name(self, name: str) -> Trajectory:
        return Trajectory(self.t, self.p_W, self.q_W_X, name, self.stamped, self._R)

    def transformed(self, R: FloatArray, t: FloatArray, s: float = 1.0) -> Trajectory:
        """Left-multiply by the similarity (s, R, t): p' = s R p + t, R' = R R_W_X."""
        R_new = np.einsum("ij,njk->nik", R, self.R_W_X)
        p_new = s * self.p_W @ R.T + t
        return Trajectory(self.t, p_new, matrix_to_quat_wxyz(R_new), self.name, self.stamped, R_new)

    def right_multiplied(self, T_X_Y: FloatArray) -> Trajectory:
        """Poses of a frame Y rigidly attached to X: T_W_Y = T_W_X T_X_Y (e.g. marker -> camera)."""
        R_W_Y = np.einsum("nij,jk->nik", self.R_W_X, T_X_Y[:3, :3])
        p_W = self.p_W + np.einsum("nij,j->ni", self.R_W_X, T_X_Y[:3, 3])
        return Trajectory(self.t, p_W, matrix_to_quat_wxyz(R_W_Y), self.name, self.stamped, R_W_Y)

    def path_length(self) -> float:
        """Total travelled distance, metres."""
        return float(np.linalg.norm(np.diff(self.p_W, axis=0), axis=1).sum()) if len(self) > 1 else 0.0
