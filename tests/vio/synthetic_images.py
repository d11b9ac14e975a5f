"""Synthetic images with exact geometry for the front-end tests: a random texture on a plane
seen through plane-induced homographies (undistorted pinhole cameras)."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray


def texture(h: int, w: int, seed: int = 0, sigma: float = 1.5) -> NDArray[np.uint8]:
    """Smoothed uniform noise stretched to 0..255 (corners everywhere, smooth enough for KLT)."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), sigma)
    img = (img - img.min()) / (img.max() - img.min()) * 255.0
    return np.round(img).astype(np.uint8)


def K_of(fx: float, fy: float, cx: float, cy: float) -> NDArray[np.float64]:
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def plane_homography(K_dst: NDArray[np.float64], K_src: NDArray[np.float64], R: NDArray[np.float64],
                     t: NDArray[np.float64], n: NDArray[np.float64], d: float) -> NDArray[np.float64]:
    """Pixel map src -> dst of the plane n^T X = d (frame src) for p_dst = R p_src + t:
    H = K_dst (R + t n^T / d) K_src^-1."""
    return K_dst @ (R + np.outer(t, n) / d) @ np.linalg.inv(K_src)


def warp(src: NDArray[np.uint8], H: NDArray[np.float64], w: int, h: int) -> NDArray[np.uint8]:
    """dst(H u) = src(u), bilinear."""
    return cv2.warpPerspective(src, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def apply(H: NDArray[np.float64], uv: NDArray[np.floating]) -> NDArray[np.float64]:
    """(n, 2) pixels mapped by the homography H."""
    p = np.concatenate([np.asarray(uv, np.float64).reshape(-1, 2), np.ones((len(uv), 1))], axis=1) @ H.T
    return p[:, :2] / p[:, 2:3]
