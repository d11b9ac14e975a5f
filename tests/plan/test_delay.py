"""The closed loop's delayed plant and the MPC's prediction over the delay (mavtool.plan.delay)."""

from __future__ import annotations

import numpy as np

from mavtool.plan.delay import DelayedPlant
from mavtool.vehicle.dynamics import rk4_step
from mavtool.vehicle.params import BebopParams

D, H = 0.06, 1.0 / 60


def test_prediction_is_the_delayed_first_order_response() -> None:
    """vz_d = 1 sent 0.03 s before t with a 0.06 s delay acts from t + 0.03: at t + D the
    prediction is vz = K (1 - exp(-0.03 / tau)) (closed form)."""
    model = BebopParams(delay_vz=D, delay_phi=D, delay_theta=D, delay_wz=D)
    plant = DelayedPlant(model, H / 4)
    t = 1.0
    plant.send(t - 0.03, np.array([0.0, 0.0, 1.0, 0.0]))
    x_hat = np.zeros(9)
    pred = plant.plan_state(x_hat, t)
    assert abs(pred[5] - model.k_vz * (1 - np.exp(-0.03 / model.tau_vz))) < 1e-9
    assert abs(pred[2] - model.k_vz * (0.03 - model.tau_vz * (1 - np.exp(-0.03 / model.tau_vz)))) < 1e-9


def test_prediction_matches_the_plant_it_predicts() -> None:
    """With equal delays the state predicted at t is where the plant is at t + D, whatever is sent at t."""
    model = BebopParams(delay_vz=D, delay_phi=D, delay_theta=D, delay_wz=D)
    h = H / 4
    plant = DelayedPlant(model, h)
    rng = np.random.default_rng(3)
    x = np.zeros(9)
    x[2] = 1.0
    t = 0.0
    for _ in range(20):  # some history
        plant.send(t, rng.uniform(-0.2, 0.2, 4))
        for _ in range(4):
            x = plant.step(x, t, h)
            t += h
    pred = plant.plan_state(x, t)
    plant.send(t, np.array([0.2, -0.2, 0.5, 1.0]))  # acts from t + D only
    n = 15  # the prediction's steps: ceil(D / h), each D / n (the same partition: the same RK4 pieces)
    for i in range(n):
        x = plant.step(x, t + i * D / n, D / n)
    assert np.max(np.abs(pred - x)) < 1e-12


def test_without_delays_the_loop_is_unchanged() -> None:
    plant = DelayedPlant(BebopParams(), H)
    x_hat = np.array([0.1, 0.2, 1.0, 0.3, -0.2, 0.1, 0.05, -0.04, 0.3])
    assert plant.plan_state(x_hat, 2.0) is x_hat
    u = np.array([0.1, -0.05, 0.4, 0.2])
    plant.send(2.0, u)
    assert np.array_equal(plant.step(x_hat, 2.0, H), rk4_step(x_hat, u, H, BebopParams()))
