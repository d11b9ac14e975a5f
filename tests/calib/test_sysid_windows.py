"""Command windows and identifiability rules of mavtool sysid (docs/methods.md §2.5), on hand-made numbers."""

from __future__ import annotations

import numpy as np
import pytest

from mavtool.calib.sysid_rules import not_identified, reasons_for
from mavtool.calib.sysid_windows import (
    commanded_spans,
    excited_spans,
    extend_uncut,
    held_input,
    split_held_out,
)


def test_command_holds_until_the_timeout_then_hover() -> None:
    """A command holds until the next one; when the stream stops (or pauses longer than the timeout) the input is 0."""
    t_cmd = np.array([1.0, 1.1, 1.2, 2.0, 2.1])  # a pause of 0.8 s after 1.2, the stream stops after 2.1
    u = np.array([0.5, -0.5, 0.3, 0.7, -0.2])
    h = held_input(t_cmd, u, 0.2)
    t = np.array([0.5, 1.05, 1.15, 1.35, 1.41, 1.9, 2.05, 2.25, 2.31, 5.0])
    np.testing.assert_array_equal(h.at(t), [0.0, 0.5, -0.5, 0.3, 0.0, 0.0, 0.7, -0.2, 0.0, 0.0])
    # the running integral by hand: 0.5*0.1 - 0.5*0.1 + 0.3*0.2 (+ 0 in the pause) + 0.7*0.1 - 0.2*0.2
    np.testing.assert_allclose(h.integral(np.array([1.4, 10.0])), [0.06, 0.06 + 0.07 - 0.04], atol=1e-15)
    np.testing.assert_allclose(commanded_spans(t_cmd, 0.2), [[1.0, 1.4], [2.0, 2.3]])


def test_cell_means_of_a_delayed_command_are_exact() -> None:
    """A fractional delay shifts the switching times inside a cell; the cell mean is the overlap-weighted value."""
    h = held_input(np.array([0.0, 0.1]), np.array([1.0, 3.0]), 0.15)  # 1 on [0, 0.1), 3 on [0.1, 0.25), then 0
    grid = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    d = 0.037
    # delayed: 1 on [0.037, 0.137), 3 on [0.137, 0.287), 0 after
    expect = [0.063 * 1 / 0.1, (0.037 * 1 + 0.063 * 3) / 0.1, (0.087 * 3) / 0.1, 0.0]
    np.testing.assert_allclose(h.cell_means(grid, d), expect, rtol=1e-12, atol=1e-15)


def test_excitation_is_a_command_that_varies_in_a_span() -> None:
    t_cmd = np.array([0.0, 0.1, 0.2, 5.0, 5.1])
    spans = commanded_spans(t_cmd, 0.2)
    np.testing.assert_array_equal(excited_spans(t_cmd, np.array([0.0, 0.0, 0.0, 1.0, -1.0]), spans), [False, True])
    np.testing.assert_array_equal(excited_spans(t_cmd, np.array([0.4, 0.4, 0.4, 0.0, 0.0]), spans), [False, False])


def test_held_out_split_keeps_the_last_fraction_of_commanded_time() -> None:
    w = np.array([[0.0, 4.0], [10.0, 14.0]])
    fit, held = split_held_out(w, 0.25)  # 2 s of 8 held out: the last 2 s of the second window
    np.testing.assert_allclose(fit, [[0.0, 4.0], [10.0, 12.0]])
    np.testing.assert_allclose(held, [[12.0, 14.0]])
    fit, held = split_held_out(w, 0.75)  # 6 s held out: 2 s of the first window and all of the second
    np.testing.assert_allclose(fit, [[0.0, 2.0]])
    np.testing.assert_allclose(held, [[2.0, 4.0], [10.0, 14.0]])
    # only a window that was not cut goes on for the settling time
    np.testing.assert_allclose(extend_uncut(np.array([[0.0, 4.0], [10.0, 12.0]]), w, w + [0.0, 0.5]), [[0.0, 4.5], [10.0, 12.0]])


@pytest.mark.parametrize(("name", "value", "ci", "word"), [
    ("K_phi", 0.9, 1.2, "95 % CI half-width 1.2 exceeds |value| 0.9"),
    ("A_x", -0.05, 0.06, "exceeds |value|"),
    ("tau_vz", 10.0, 0.01, "time constant at its fit bound"),
    ("tau_wz", 0.001, 1e-5, "time constant at its fit bound"),
    ("delay_vz", 0.5, 0.001, "delay at its fit bound"),
    ("delay_phi", 0.004, 0.02, "exceeds max(|value|, delay_resolution_s) = 0.01"),
])
def test_not_identified_reasons(name: str, value: float, ci: float, word: str) -> None:
    r = not_identified(name, value, ci, max_delay=0.5, delay_resolution=0.01)
    assert r is not None and word in r


def test_identified_values_have_no_reason() -> None:
    values = {"K_phi": 0.9, "tau_phi": 0.24, "A_x": 0.2, "delay_phi": 0.0, "delay_vz": 0.06}
    ci = {"K_phi": 0.01, "tau_phi": 0.01, "A_x": 0.19, "delay_phi": 0.004, "delay_vz": 0.002}
    assert reasons_for(values, ci, max_delay=0.5, delay_resolution=0.01) == {}
    # a zero delay known to 4 ms is identified; known to 40 ms it is not
    assert list(reasons_for(values, dict(ci, delay_phi=0.04), 0.5, 0.01)) == ["delay_phi"]
