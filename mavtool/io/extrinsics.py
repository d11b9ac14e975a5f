"""Fixed transforms from files: the output of ``mavtool calib-mocap``, a synthetic log's
truth JSON, or any JSON/YAML holding a 4x4 matrix.

Accepted layouts (``key`` defaults to ``T_M_C``, the camera in the mocap marker frame):
a bare 4x4 list; ``{key: 4x4}``; ``{key: {"matrix": 4x4, ...}}``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray


def _matrix(obj: Any) -> FloatArray | None:
    if isinstance(obj, dict) and "matrix" in obj:
        obj = obj["matrix"]
    try:
        T = np.asarray(obj, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    return T if T.shape == (4, 4) else None


def read_transform(path: str | os.PathLike[str], key: str = "T_M_C") -> FloatArray:
    """The 4x4 rigid transform stored in ``path`` (JSON or YAML); checks that it is rigid."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise BadInput(p, f"cannot read transform file ({exc.strerror})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError:
        import yaml

        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise BadInput(p, f"neither JSON nor YAML ({str(exc).splitlines()[0]})") from None
    T = _matrix(doc)
    if T is None and isinstance(doc, dict) and key in doc:
        T = _matrix(doc[key])
    if T is None:
        raise BadInput(p, f"no 4x4 matrix (bare, or under the key {key!r})")
    R = T[:3, :3]
    if not np.isfinite(T).all() or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or abs(np.linalg.det(R) - 1) > 1e-6:
        raise BadInput(p, f"{key}: not a rigid transform (rotation part not orthonormal)")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise BadInput(p, f"{key}: last row must be 0 0 0 1")
    return T
