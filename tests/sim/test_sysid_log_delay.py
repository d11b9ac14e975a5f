"""The --channel all flight honours the model's input delays (mavtool.sim.sysid_log.simulate_flight)."""

from __future__ import annotations

import numpy as np

from mavtool.sim.sysid_log import SysidLogParams, simulate_flight
from mavtool.vehicle.delay import applied_inputs
from mavtool.vehicle.params import BebopParams

QUIET = SysidLogParams(sigma_acc=0.0, sigma_att_rate=0.0)


def test_attitude_follows_the_command_sent_a_delay_earlier() -> None:
    d = (0.045, 0.07, 0.0, 0.0)  # phi, theta: neither a whole number of 1/300 s steps
    model = BebopParams(delay_phi=d[0], delay_theta=d[1])
    sim = simulate_flight(3.0, 2, model, QUIET)
    t, X, h = sim["t_x"], sim["x"], 1.0 / QUIET.sim_rate_hz
    ti = t[1:-1]
    u = applied_inputs(ti, sim["t_cmd"], sim["u"], d)
    sw = np.concatenate([sim["t_cmd"] + d[0], sim["t_cmd"] + d[1], sim["t_cmd"]])
    away = np.min(np.abs(ti[:, None] - sw[None, :]), axis=1) > 1.5 * h
    for i, (k, tau, c) in enumerate(((model.k_phi, model.tau_phi, 0), (model.k_theta, model.tau_theta, 1))):
        y = X[:, 6 + i]
        resid = (y[2:] - y[:-2]) / (2 * h) - (k * u[:, c] - y[1:-1]) / tau
        assert np.max(np.abs(resid[away])) < 1e-4
    # the undelayed command would not explain it
    y = X[:, 7]
    resid0 = (y[2:] - y[:-2]) / (2 * h) - (model.k_theta * applied_inputs(ti, sim["t_cmd"], sim["u"], (0, 0, 0, 0))[:, 1] - y[1:-1]) / model.tau_theta
    assert np.max(np.abs(resid0[away])) > 1e-2
