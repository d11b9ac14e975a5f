"""The tracker's fast numeric steps give exactly the tracks of straightforward ones.

The references are written here from the filter's equations (docs/methods.md §5 and the model of
:mod:`mavtool.track.kalman`), not from the shipped helpers: the matrices F, Q and H built in
this file, H P, H P^T and x H^T as matrix products, Mahalanobis distances by ``solve`` and
``slogdet``, ``np.linalg.norm`` distances, ``scipy``'s chi-square quantile for every gate, the
Hungarian solver for every association, set differences by ``np.setdiff1d``, every far
detection spawned (and deleted), no cheap gate pre-test. They are given to the tracker as a
:class:`~mavtool.track.steps.TrackKernels`; the tracks (ids, states, covariances, hits,
times) must be identical, bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from mavtool.track import kalman
from mavtool.track.assignment import assign, unique_pairs
from mavtool.track.params import TrackParams
from mavtool.track.steps import TrackKernels, surely_outside
from mavtool.track.tracker import Tracker

FloatArray = NDArray[np.float64]

# ---------------------------------------------------------------- the model, written here

#: H: the measurement z = (p, s) of the state (p, v, s)
H = np.zeros((6, 9))
H[:3, :3] = np.eye(3)
H[3:, 6:] = np.eye(3)


def cv_transition(dt: float) -> FloatArray:
    """F = [[I, dt I, 0], [0, I, 0], [0, 0, I]] (docs/methods.md §5)."""
    F = np.eye(9)
    for i in range(3):
        F[i, 3 + i] = dt
    return F


def cv_process_noise(dt: float, q: float, q_s: float) -> FloatArray:
    """Q of white acceleration (density q, m^2/s^3) on (p, v) and a random walk (q_s, m^2/s)
    on s: the integral of F(tau) G Qc G^T F(tau)^T over [0, dt] in closed form,
    q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]] and q_s dt I."""
    Q = np.zeros((9, 9))
    for i in range(3):
        Q[i, i] = q * dt**3 / 3.0
        Q[i, 3 + i] = Q[3 + i, i] = q * dt**2 / 2.0
        Q[3 + i, 3 + i] = q * dt
        Q[6 + i, 6 + i] = q_s * dt
    return Q


def sym(P: FloatArray) -> FloatArray:
    return 0.5 * (P + np.swapaxes(P, -1, -2))


# ---------------------------------------------------------------- straightforward references


def ref_predict(x: FloatArray, P: FloatArray, dt: float, q: float, q_s: float) -> tuple[FloatArray, FloatArray]:
    F = cv_transition(dt)
    return x @ F.T, sym(F @ P @ F.T + cv_process_noise(dt, q, q_s))


def ref_innovation(x: FloatArray, P: FloatArray, z: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray]:
    y = z[None, :, :] - (x @ H.T)[:, None, :]
    S = (H @ P @ H.T)[:, None, :, :] + R[None, :, :, :]
    return y, S


def ref_update_many(x: FloatArray, P: FloatArray, z: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Joseph form with the matrix H: K = P H^T S^-1, P' = (I - K H) P (I - K H)^T + K R K^T."""
    HP = H @ P
    S = HP @ H.T + R
    K = np.swapaxes(np.linalg.solve(S, HP), -1, -2)
    x_new = x + np.einsum("mij,mj->mi", K, z - x @ H.T)
    IKH = np.eye(9) - K @ H
    return x_new, sym(IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2))


def ref_mahalanobis2_log_det(y: FloatArray, S: FloatArray) -> tuple[FloatArray, FloatArray]:
    d2 = np.einsum("...i,...i->...", y, np.linalg.solve(S, y[..., None])[..., 0])
    return d2, np.linalg.slogdet(S)[1]


def ref_assign(d2: FloatArray, log_det_S: FloatArray, gate: float) -> NDArray[np.int64]:
    """The Hungarian solver on the negative log-likelihoods, prohibitive outside the gate."""
    ok = d2 <= gate
    if d2.size == 0 or not ok.any():
        return np.zeros((0, 2), dtype=np.int64)
    nll = 0.5 * (d2 + log_det_S)
    rows, cols = linear_sum_assignment(np.where(ok, nll, 1e6 + 10.0 * float(np.abs(nll[ok]).max())))
    keep = ok[rows, cols]
    return np.stack([rows[keep], cols[keep]], axis=1).astype(np.int64)


REF_KERNELS = TrackKernels(
    predict=ref_predict,
    innovation=ref_innovation,
    update_many=ref_update_many,
    mahalanobis2_log_det=ref_mahalanobis2_log_det,
    gate_threshold=lambda prob, dof: float(chi2.ppf(prob, dof)),
    assign=ref_assign,
    distances=lambda a, b: np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1),
    camera_distance=lambda p, c: np.linalg.norm(p - c, axis=1),
    drop_far_spawns=lambda new, z, p_W_cam, max_distance: (new, 0),  # spawn them; deletion removes them
    surely_outside=lambda y, S, gate: np.zeros(y.shape[:-1], dtype=bool),
    unused=lambda n, used: np.setdiff1d(np.arange(n), used),
    unused_mask=lambda n, used: ~np.isin(np.arange(n), used),
)


# ---------------------------------------------------------------- tracker


def walker_steps(seed: int, n: int = 8, frames: int = 120) -> list[tuple[float, dict[str, Any]]]:
    """Walkers (some beyond max_distance, listed before and after near ones), dropouts,
    fragments beside walker 0 and a newcomer; camera at the origin."""
    rng = np.random.default_rng(seed)
    p0 = rng.uniform([1, -3, 0.9], [7.5, 3, 0.9], size=(n, 3))
    v = rng.uniform(-1.2, 1.2, size=(n, 3)) * [1, 1, 0]
    size = np.tile([0.6, 0.6, 1.8], (n + 2, 1))
    steps = []
    for k in range(frames):
        t = k / 30
        p = p0 + v * t + rng.normal(0, 0.03, p0.shape)
        seen = rng.random(n) > 0.25
        if k % 7 == 0:  # a fragment beside walker 0
            p, seen = np.vstack([p, p[:1] + [0.1, 0.1, 0.0]]), np.append(seen, True)
        if k > 60:  # a newcomer
            p, seen = np.vstack([p, [[2.0, 0.0, 0.9]]]), np.append(seen, True)
        p = p[seen]
        m = len(p)
        c = np.tile(0.05**2 * np.eye(3), (m, 1, 1)) * rng.uniform(0.5, 2.0, (m, 1, 1))
        steps.append((t, dict(p_W=p, size=size[:m], cov_p=c, cov_s=c, yaw=rng.uniform(-1, 1, m),
                              p_W_cam=np.zeros(3), cov_ps=0.1 * c)))
    return steps


def run_tracker(steps: list[tuple[float, dict[str, Any]]], params: TrackParams,
                kernels: TrackKernels | None = None) -> list[list[tuple[Any, ...]]]:
    tr = Tracker(params) if kernels is None else Tracker(params, kernels)
    out = []
    for t, kw in steps:
        every = tr.step(t, **kw)
        shown = tr.tracks(confirmed_only=True)
        out.append([(tk.id, tk.x, tk.P, tk.yaw, tk.hits, tk.last_seen, tk.t) for tk in every + shown])
    return out


def assert_same_tracks(a: list[list[tuple[Any, ...]]], b: list[list[tuple[Any, ...]]], atol: float = 0.0) -> None:
    """The same ids, hits and times; states and covariances equal (within ``atol``)."""
    assert len(a) == len(b)
    for fa, fb in zip(a, b, strict=True):
        assert [x[0] for x in fa] == [x[0] for x in fb]
        for xa, xb in zip(fa, fb, strict=True):
            np.testing.assert_allclose(xa[1], xb[1], rtol=0, atol=atol)
            np.testing.assert_allclose(xa[2], xb[2], rtol=0, atol=atol)
            assert xa[3:] == xb[3:]


@pytest.mark.parametrize("imm", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_tracker_equals_reference(seed: int, imm: bool) -> None:
    steps = walker_steps(seed)
    par = TrackParams(imm=imm)
    fast = run_tracker(steps, par)
    slow = run_tracker(steps, par, REF_KERNELS)
    assert sum(len(f) for f in fast) > 500
    assert max(tk[0] for f in fast for tk in f) > 8  # far detections used up ids
    # the CV filter bit for bit; the IMM's model probabilities take the likelihoods, whose
    # reference (solve, slogdet) rounds differently from the Cholesky factor
    assert_same_tracks(fast, slow, atol=1e-9 if imm else 0.0)


def test_default_kernels_are_the_fast_ones() -> None:
    steps = walker_steps(3, frames=40)
    assert_same_tracks(run_tracker(steps, TrackParams()), run_tracker(steps, TrackParams(), TrackKernels()))


def test_snapshots_do_not_change_later() -> None:
    steps = walker_steps(2, frames=20)
    tr = Tracker()
    tr.step(steps[0][0], **steps[0][1])
    snap = tr.tracks()
    kept = [(tk.x.copy(), tk.P.copy()) for tk in snap]
    for t, kw in steps[1:]:
        tr.step(t, **kw)
    for tk, (x, P) in zip(snap, kept, strict=True):
        assert np.array_equal(tk.x, x) and np.array_equal(tk.P, P)


def test_kalman_indexing_equals_products() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 9, 9))
    P = A @ np.swapaxes(A, -1, -2) + np.eye(9)
    B = rng.normal(size=(5, 6, 6))
    R = B @ np.swapaxes(B, -1, -2) + 0.1 * np.eye(6)
    x, z = rng.normal(size=(5, 9)), rng.normal(size=(5, 6))
    for fast, slow in zip(kalman.update_many(x, P, z, R), ref_update_many(x, P, z, R), strict=True):
        assert np.array_equal(fast, slow)
    for fast, slow in zip(kalman.innovation(x, P, z[:3], R[:3]), ref_innovation(x, P, z[:3], R[:3]), strict=True):
        assert np.array_equal(fast, slow)
    for dt in (1 / 60, 0.0166667, 1 / 60):  # the second 1/60 comes from the cache
        for fast, slow in zip(kalman.predict(x, P, dt, 3.0, 0.05), ref_predict(x, P, dt, 3.0, 0.05), strict=True):
            assert np.array_equal(fast, slow)
    y = rng.normal(size=(5, 6))
    S = B @ np.swapaxes(B, -1, -2) + 0.1 * np.eye(6)
    for fast, slow in zip(kalman.mahalanobis2_log_det(y, S), ref_mahalanobis2_log_det(y, S), strict=True):
        np.testing.assert_allclose(fast, slow, rtol=1e-10)


def test_surely_outside_is_a_lower_bound() -> None:
    rng = np.random.default_rng(9)
    A = rng.normal(size=(4000, 3, 3)) * rng.uniform(0.01, 1.0, (4000, 1, 1))
    S = A @ np.swapaxes(A, -1, -2) + 1e-4 * np.eye(3)
    y = rng.normal(size=(4000, 3)) * rng.uniform(0.01, 3.0, (4000, 1))
    gate = 11.34
    out = surely_outside(y, S, gate)
    d2 = np.einsum("ni,nij,nj->n", y, np.linalg.inv(S), y)
    assert 0.1 < out.mean() < 0.9
    assert np.all(d2[out] >= 2 * gate * (1 - 1e-9))


def test_unique_pairs_are_the_solvers_choice() -> None:
    rng = np.random.default_rng(5)
    seen_unique = 0
    for _ in range(300):
        nt, nd = rng.integers(1, 6, size=2)
        d2 = rng.uniform(0, 30, size=(nt, nd))
        ld = rng.normal(0, 3, size=(nt, nd))
        gate = float(rng.uniform(1, 20))
        seen_unique += unique_pairs(d2 <= gate) is not None
        assert np.array_equal(assign(d2, ld, gate), ref_assign(d2, ld, gate))
    assert 50 < seen_unique < 290
