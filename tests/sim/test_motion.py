"""Motions and scenarios: analytic derivatives, the scenario specifications of the issue."""

from __future__ import annotations

import numpy as np
import pytest

from mavtool.sim.imu_model import ImuClock, specific_force_I
from mavtool.sim.mocap_model import MocapParams
from mavtool.sim.motion import G, smooth_triangle
from mavtool.sim.scenarios import SCENARIOS, get_scenario
from mavtool.sim.scene import table_a2_T_C_I


def _vee(S: np.ndarray) -> np.ndarray:
    return np.stack([S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]], axis=-1) / 2


@pytest.mark.parametrize("name", ["vio-lab", "pedestrians"])
def test_mav_derivatives_match_finite_differences(name: str) -> None:
    mav = get_scenario(name).mav
    t = np.linspace(0.5, 59.5, 400)
    h = 1e-4
    s0, sp, sm = mav.state(t), mav.state(t + h), mav.state(t - h)
    np.testing.assert_allclose(s0.v_W, (sp.p_W - sm.p_W) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(s0.a_W, (sp.v_W - sm.v_W) / (2 * h), atol=1e-6)
    # body rate: R^T dR/dt = [omega]x
    dR = (sp.R_W_X - sm.R_W_X) / (2 * h)
    omega_fd = _vee(np.einsum("nji,njk->nik", s0.R_W_X, dR))
    np.testing.assert_allclose(s0.omega_X, omega_fd, atol=1e-6)
    # rotations are orthonormal
    np.testing.assert_allclose(np.einsum("nji,njk->nik", s0.R_W_X, s0.R_W_X), np.broadcast_to(np.eye(3), (400, 3, 3)), atol=1e-12)


def test_quadrotor_attitude_follows_thrust() -> None:
    """Roll/pitch come from the acceleration: the specific force has (almost) no horizontal body
    component (the thrust is along body z), to second order in the tilt."""
    st = get_scenario("vio-lab").mav.state(np.linspace(0, 60, 2000))
    f = specific_force_I(st)
    tilt = np.linalg.norm(st.a_W[:, :2], axis=1) / G
    assert np.all(np.abs(f[:, :2]).max(axis=1) < 0.6 * G * tilt**2 + 1e-9)
    assert np.all(f[:, 2] > 9.0)


def test_vio_lab_flight_envelope() -> None:
    scene = get_scenario("vio-lab")
    st = scene.mav.state(np.linspace(0, scene.duration_s, 20000))
    speed = np.linalg.norm(st.v_W, axis=1)
    assert 1.4 < speed.max() < 1.7
    yaw = np.unwrap(np.arctan2(st.R_W_X[:, 1, 0], st.R_W_X[:, 0, 0]))
    assert np.ptp(yaw) > np.pi  # yaw changes that sweep the room
    room = scene.room
    assert room is not None and room.size == (8.0, 6.0, 3.0)
    margin = np.minimum(st.p_W - room.lo, room.hi - st.p_W)
    assert margin.min() > 0.5
    for prim in scene.static:  # furniture stays clear of the path (0.6 m)
        c = np.asarray(prim.center)
        assert np.min(np.linalg.norm(st.p_W[:, :2] - c[:2], axis=1)) > 1.0


def test_pedestrians_walk_cross_and_occlude() -> None:
    scene = get_scenario("pedestrians")
    t = np.linspace(0, scene.duration_s, 4001)
    (a, b) = scene.obstacles
    pa, va, _ = a.motion.centre_yaw(t)
    pb, _, _ = b.motion.centre_yaw(t)
    assert a.size == b.size == (0.8, 0.8, 1.8)
    sa = np.linalg.norm(va, axis=1)
    # ~1.2 m/s: the mean speed (a back-and-forth covers 4 half-strokes per period) and the peak
    assert np.mean(sa) == pytest.approx(1.2, rel=0.02) and sa.max() < 1.55
    assert np.min(np.linalg.norm(pa - pb, axis=1)) > 0.8 * np.sqrt(2)  # boxes never touch
    # the paths cross: the segments swept by the two centres (their extreme points) intersect in the plane
    def sweep(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = p[:, :2] - p[0, :2]
        far = p[np.argmax(np.linalg.norm(d, axis=1)), :2]
        return p[np.argmax(np.linalg.norm(p[:, :2] - far, axis=1)), :2], far

    (a0, a1), (b0, b1) = sweep(pa), sweep(pb)
    # a0 + u (a1 - a0) = b0 + v (b1 - b0) with u, v in (0, 1)
    u, v = np.linalg.solve(np.column_stack([a1 - a0, b0 - b1]), b0 - a0)
    assert 0.1 < u < 0.9 and 0.1 < v < 0.9
    assert np.linalg.norm(a1 - a0) > 1.0 and np.linalg.norm(b1 - b0) > 1.0  # walks, not jitter
    # occlusion from the MAV: bearing intervals of the two boxes overlap at some instants
    mav = scene.mav.state(t).p_W
    half_angle = lambda p: np.arctan2(0.4 * np.sqrt(2), np.linalg.norm(p[:, :2] - mav[:, :2], axis=1))  # noqa: E731
    bearing = lambda p: np.arctan2(p[:, 1] - mav[:, 1], p[:, 0] - mav[:, 0])  # noqa: E731
    overlap = np.abs(bearing(pa) - bearing(pb)) < 0.5 * (half_angle(pa) + half_angle(pb))
    assert 0.02 < overlap.mean() < 0.5
    # hover: the MAV drifts by a few cm only
    assert np.ptp(mav, axis=0).max() < 0.15


def test_smooth_triangle_is_a_unit_back_and_forth() -> None:
    s = smooth_triangle(4.0)
    t = np.linspace(0, 8, 8001)
    x = s.derivative(t, 0)
    assert x.max() == pytest.approx(1.0, abs=1e-3) and x.min() == pytest.approx(-1.0, abs=1e-3)
    v = np.abs(s.derivative(t, 1))
    assert np.mean(v) == pytest.approx(4 / 4.0, rel=1e-3)  # total variation 4 per period
    assert v.max() < 1.25  # near-constant speed with smooth turns


def test_static_obstacles_distances() -> None:
    scene = get_scenario("static-obstacles")
    p = scene.mav.state(np.array([0.0])).p_W[0]
    d = [np.linalg.norm(np.asarray(ob.motion.center)[:2] - p[:2]) for ob in scene.obstacles]  # type: ignore[union-attr]
    assert len(d) == 2 and all(1.5 <= x <= 4.0 for x in d)


def test_imu_clock_and_extrinsics() -> None:
    rng = np.random.default_rng(0)
    t = ImuClock(250.0, 0.001, 12.0, 20e-6).stamps(0.0, 100.0, rng)
    assert np.all(np.diff(t) > 0) and len(t) == pytest.approx(25000, abs=2)
    assert np.median(np.diff(t)) == pytest.approx(1 / 250 * (1 + 12e-6), rel=1e-4)
    T = table_a2_T_C_I()
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    # FLU body x (forward) is the optical z axis, to Table A-2's ~0.3 deg
    assert (T[:3, :3] @ np.array([1.0, 0, 0]))[2] > 0.9999
    T_M_C = MocapParams().T_M_C()
    assert 0.05 < np.linalg.norm(T_M_C[:3, 3]) < 0.12


def test_registry_names() -> None:
    assert set(SCENARIOS) == {"vio-lab", "static-obstacles", "pedestrians", "imu-static"}
    with pytest.raises(KeyError, match="known"):
        get_scenario("nope")
