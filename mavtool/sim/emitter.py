"""The D435's active infrared projector: a fixed pseudo-random dot pattern and its irradiance on surfaces.

Off unless a projector pose is given to the shader (:func:`mavtool.sim.render.shade_infrared`);
the pose is :func:`emitter_pose` of the left imager.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from mavtool.params import Params, params_from_mapping

FloatArray = NDArray[np.floating[Any]]


@dataclass(frozen=True)
class EmitterParams(Params):
    """Active infrared projector (off unless a projector pose is given to the shader).

    A fixed pseudo-random pattern of ``n_dots`` Gaussian dots in the projector's normalised
    image coordinates (x/z, y/z) within +-``half_x``, +-``half_y``, dot std ``dot_sigma``
    (normalised units; 0.0035 is ~0.75 px of the 424 x 240 imagers). Irradiance on a surface
    point p: ``gain_dn * albedo * dot(p) * max(n . u, 0) / max(r^2, 0.04 m^2)`` with u the
    unit vector to the projector and r its distance (inverse-square falloff, DN at 1 m on a
    white surface facing the projector). The projector sits ``offset_m`` along x_C of the
    left imager (between the two imagers) with the camera's orientation. Shadows cast by
    solids on the projector side are not modelled.

    Ranges: ``n_dots`` 1..1e7, ``half_x``/``half_y`` in (0, 10] (up to a 84 deg half field),
    ``dot_sigma`` in (0, 0.1], ``gain_dn`` >= 0, ``offset_m`` any, ``seed`` >= 0.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "n_dots": "[1, 10000000]", "half_x": "(0, 10]", "half_y": "(0, 10]", "dot_sigma": "(0, 0.1]", "gain_dn": ">= 0",
        "offset_m": "any", "seed": ">= 0",
    }
    n_dots: int = 5000
    half_x: float = 1.3
    half_y: float = 0.85
    dot_sigma: float = 0.0035
    gain_dn: float = 150.0
    offset_m: float = 0.025
    seed: int = 435

    @classmethod
    def from_mapping(cls, m: dict[str, Any] | None) -> EmitterParams:
        return params_from_mapping(cls, m)


DEFAULT_EMITTER = EmitterParams()
EMITTER_RES = 0.002
"""Pattern image resolution (normalised projector units per pattern pixel)."""


@functools.lru_cache(maxsize=4)
def emitter_pattern(params: EmitterParams = DEFAULT_EMITTER) -> NDArray[np.float32]:
    """(rows, cols) float32 dot pattern over the projector's normalised coordinates, peak ~1;
    pattern pixel (i, j) is at (x, y) = (j * EMITTER_RES - half_x, i * EMITTER_RES - half_y)."""
    import cv2

    cols = round(2 * params.half_x / EMITTER_RES) + 1
    rows = round(2 * params.half_y / EMITTER_RES) + 1
    rng = np.random.default_rng(params.seed)
    img = np.zeros((rows, cols), dtype=np.float32)
    j = rng.integers(0, cols, params.n_dots)
    i = rng.integers(0, rows, params.n_dots)
    np.add.at(img, (i, j), 1.0)
    s = params.dot_sigma / EMITTER_RES
    img = cv2.GaussianBlur(img, (0, 0), s) * np.float32(2.0 * np.pi * s * s)
    img.setflags(write=False)
    return img


def emitter_dots(
    p_W: FloatArray, normal_W: FloatArray, T_W_E: FloatArray, params: EmitterParams = DEFAULT_EMITTER
) -> FloatArray:
    """(H, W) projector irradiance factor ``dot * max(n . u, 0) / max(r^2, 0.04)`` (1/m^2) at the
    hit points, for a projector at pose ``T_W_E`` (optical axes like the camera's)."""
    import cv2

    T_E_W = np.linalg.inv(np.asarray(T_W_E, dtype=np.float64))
    R = [[float(v) for v in row] for row in T_E_W[:3, :3]]
    tE = [float(v) for v in T_E_W[:3, 3]]
    P = [p_W[..., a] for a in range(3)]
    q = [R[k][0] * P[0] + R[k][1] * P[1] + R[k][2] * P[2] + tE[k] for k in range(3)]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = 1.0 / q[2]
        mx = (q[0] * inv_z + params.half_x) * (1.0 / EMITTER_RES)
        my = (q[1] * inv_z + params.half_y) * (1.0 / EMITTER_RES)
        ok = (q[2] > 0) & np.isfinite(mx) & np.isfinite(my)
        mx = np.where(ok, mx, -10.0).astype(np.float32)
        my = np.where(ok, my, -10.0).astype(np.float32)
        dots = cv2.remap(emitter_pattern(params), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        r2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2]
        # n . u with u = (e - p) / r; the normal in E: rotate normal_W
        n = [normal_W[..., a] for a in range(3)]
        nE = [R[k][0] * n[0] + R[k][1] * n[1] + R[k][2] * n[2] for k in range(3)]
        cos = -(nE[0] * q[0] + nE[1] * q[1] + nE[2] * q[2]) / np.sqrt(r2)
        out = dots * np.maximum(cos, 0.0) / np.maximum(r2, 0.04)
    return np.where(ok, out, 0.0)


def emitter_pose(T_W_C1: FloatArray, emitter: EmitterParams = DEFAULT_EMITTER) -> FloatArray:
    """T_W_E of the active projector: ``emitter.offset_m`` along x_C of the left imager C1."""
    T_C1_E = np.eye(4)
    T_C1_E[0, 3] = emitter.offset_m
    return np.asarray(T_W_C1, dtype=np.float64) @ T_C1_E
