"""Plausibility checks shared by the calibration commands (positions of mocap and pose streams)."""

from __future__ import annotations

#: a mocap or pose position further than this from the origin is not a measurement (m)
MAX_POSITION_M = 1e5


def check_positions(path: object, topic: str | None, t: object, p_W: object) -> None:
    """BadInput naming the first pose whose position lies beyond :data:`MAX_POSITION_M` (an absurd value)."""
    import numpy as np

    from mavtool.errors import BadInput

    p = np.asarray(p_W, dtype=np.float64)
    far = np.any(np.abs(p) > MAX_POSITION_M, axis=-1)
    if np.any(far):
        i = int(np.flatnonzero(far)[0])
        stamp = float(np.asarray(t, dtype=np.float64)[i])
        raise BadInput(
            str(path),
            f"pose at message index {i} (t = {stamp:.9f} s) is {float(np.abs(p[i]).max()):.3g} m from the origin: "
            f"not a measurement (above {MAX_POSITION_M:g} m)",
            topic,
        )
