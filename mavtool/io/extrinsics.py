"""Fixed transforms from files and metadata: the output of ``mavtool calib-mocap``, a
synthetic log's truth JSON, a Kalibr-style YAML, or any JSON/YAML holding a matrix.

Accepted layouts: a bare 4x4 (or 3x4) nested list; ``{"matrix": M}``; ``{key: M}`` or
``{key: {"matrix": M, ...}}`` for the first of ``keys`` present (default ``T_M_C``, the
camera in the mocap marker frame). The result is checked to be a finite rigid transform.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.io.textfile import read_text

#: rotation parts rounded to ~5 decimals in hand-written files still pass
ORTHONORMAL_ATOL = 1e-4


def parse_transform(data: Any, source: str | os.PathLike[str], keys: tuple[str, ...] = ("T_M_C",)) -> FloatArray:
    """The 4x4 rigid transform held by ``data`` (see the module docstring); BadInput naming ``source``."""
    if isinstance(data, dict):
        for k in keys:
            if k in data:
                return parse_transform(data[k], source, ())
        if "matrix" in data:
            return parse_transform(data["matrix"], source, ())
        wanted = f" or one of the keys {', '.join(keys)}" if keys else ""
        raise BadInput(source, f"no transform found (expected a 4x4 matrix{wanted})")
    if not isinstance(data, list | tuple | np.ndarray):
        raise BadInput(source, f"transform is not a 4x4 matrix of numbers (found {type(data).__name__})")
    try:
        T = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise BadInput(source, "transform is not a 4x4 matrix of numbers") from exc
    if T.shape == (3, 4):
        T = np.vstack([T, [0.0, 0.0, 0.0, 1.0]])
    if T.shape != (4, 4):
        raise BadInput(source, f"transform must be a 4x4 (or 3x4) matrix, got shape {T.shape}")
    return check_rigid(T, source)


def check_rigid(T: FloatArray, source: str | os.PathLike[str] | None, what: str | None = None,
                atol: float = ORTHONORMAL_ATOL) -> FloatArray:
    """``T`` (4, 4) when it is a finite rigid transform (``R R^T = I`` within ``atol``, no reflection,
    last row 0 0 0 1), else BadInput naming ``source`` (and ``what``)."""
    T = np.asarray(T, dtype=np.float64)
    name = f"{what}: " if what else ""
    if T.shape != (4, 4):
        raise BadInput(source, f"{name}transform must be a 4x4 matrix, got shape {T.shape}")
    if not np.isfinite(T).all():
        raise BadInput(source, f"{name}transform has a NaN or infinite entry")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=atol) or np.linalg.det(R) < 0:
        raise BadInput(source, f"{name}not a rigid transform (rotation part not orthonormal)")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise BadInput(source, f"{name}not a rigid transform (last row must be 0 0 0 1)")
    return T


def read_transform(path: str | os.PathLike[str], keys: tuple[str, ...] = ("T_M_C",)) -> FloatArray:
    """The 4x4 rigid transform stored in the JSON or YAML file ``path``."""
    p = Path(path)
    text = read_text(p, "transform file")
    try:
        try:
            doc = json.loads(text)
        except json.JSONDecodeError:
            import yaml

            try:
                doc = yaml.safe_load(text)
            except yaml.YAMLError as exc:
                raise BadInput(p, f"transform file is neither JSON nor YAML ({str(exc).splitlines()[0]})") from exc
        return parse_transform(doc, p, keys)
    except RecursionError as err:
        raise BadInput(p, "transform file is nested too deeply") from err
