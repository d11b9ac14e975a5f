"""Command windows of an identification log (docs/methods.md §2.5): what the vehicle was told, when.

bebop_autonomy holds the last ``cmd_vel`` until the next one arrives; when none arrives for
longer than its ``cmd_vel_timeout`` the driver sends a zero command and the Bebop hovers
(its autopilot brakes). Here:

- A command holds from its stamp until the next command or until ``timeout`` seconds after
  it, whichever comes first; after that the input is hover (zero commands) until the next
  command. Before the first command the input is hover too.
- A *commanded span* is a run of commands whose gaps are all at most ``timeout``; it lasts
  from its first command to its last command plus ``timeout``.
- A channel is *excited* in a span when its command varies there (peak-to-peak above
  ``EXCITATION_EPS`` in normalised units).
- The input as a function of time is piecewise constant; :class:`HeldInput` holds its
  breakpoints and running integral, so that a copy shifted by any (non-integer) delay can be
  averaged exactly over the cells of a simulation grid.

Units: s; inputs in model units (rad, m/s, rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.geometry import FloatArray

#: peak-to-peak of a channel's normalised command (cmd_vel units) above which it is excited
EXCITATION_EPS = 1e-6


@dataclass(frozen=True)
class HeldInput:
    """A piecewise-constant input: value ``v[j]`` on ``[s[j], s[j+1])`` (``s`` ascending, the last
    piece open-ended) and 0 before ``s[0]``; ``U[j]`` = integral of the input up to ``s[j]``."""

    s: FloatArray
    v: FloatArray
    U: FloatArray

    def integral(self, t: FloatArray) -> FloatArray:
        """The integral of the input from -inf to each of ``t`` (exact)."""
        j = np.searchsorted(self.s, t, side="right") - 1
        jj = np.clip(j, 0, None)
        return np.where(j >= 0, self.U[jj] + self.v[jj] * (t - self.s[jj]), 0.0)

    def cell_means(self, grid: FloatArray, delay: float) -> FloatArray:
        """Mean of the input delayed by ``delay`` (s) over each cell ``[grid[i], grid[i+1])``."""
        U = self.integral(grid - delay)
        return np.diff(U) / np.diff(grid)

    def at(self, t: FloatArray) -> FloatArray:
        """The input's value at ``t`` (right-continuous)."""
        j = np.searchsorted(self.s, t, side="right") - 1
        return np.where(j >= 0, self.v[np.clip(j, 0, None)], 0.0)


def held_input(t_cmd: FloatArray, u: FloatArray, timeout: float) -> HeldInput:
    """One channel's commands ``u`` (n,) at stamps ``t_cmd`` (n,) held with the driver's ``timeout`` (s)."""
    t_cmd = np.asarray(t_cmd, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    stop = t_cmd + timeout  # when each command would time out
    nxt = np.append(t_cmd[1:], np.inf)
    lapsed = stop < nxt  # the command times out before the next one: a hover piece follows
    s = np.concatenate([t_cmd, stop[lapsed]])
    v = np.concatenate([u, np.zeros(int(lapsed.sum()))])
    order = np.argsort(s, kind="stable")
    s, v = s[order], v[order]
    lengths = np.diff(s)
    U = np.concatenate([[0.0], np.cumsum(v[:-1] * lengths)])
    return HeldInput(s, v, U)


def commanded_spans(t_cmd: FloatArray, timeout: float) -> FloatArray:
    """(m, 2) [start, end] of the runs of commands with gaps of at most ``timeout`` (s); end = the
    run's last stamp + ``timeout``."""
    t_cmd = np.asarray(t_cmd, dtype=np.float64)
    if t_cmd.size == 0:
        return np.zeros((0, 2))
    brk = np.flatnonzero(np.diff(t_cmd) > timeout)
    first = np.concatenate([[0], brk + 1])
    last = np.concatenate([brk, [t_cmd.size - 1]])
    return np.stack([t_cmd[first], t_cmd[last] + timeout], axis=1)


def excited_spans(t_cmd: FloatArray, cmd: FloatArray, spans: FloatArray) -> np.ndarray:
    """Bool (m,): whether the normalised command ``cmd`` (n,) varies inside each span."""
    out = np.zeros(len(spans), dtype=bool)
    idx = np.searchsorted(spans[:, 0], t_cmd, side="right") - 1  # the span each command belongs to
    for k in range(len(spans)):  # spans, not samples: a handful per log
        c = cmd[idx == k]
        out[k] = c.size > 1 and float(np.ptp(c)) > EXCITATION_EPS
    return out


def in_windows(t: FloatArray, windows: FloatArray) -> np.ndarray:
    """Bool mask of the times ``t`` inside any of the ``windows`` (m, 2) [start, end]."""
    mask = np.zeros(len(t), dtype=bool)
    for a, b in windows:  # windows, not samples
        mask |= (t >= a) & (t <= b)
    return mask


def split_held_out(windows: FloatArray, fraction: float) -> tuple[FloatArray, FloatArray]:
    """Windows (m, 2) cut so that the last ``fraction`` of their total duration is held out;
    returns (fit windows, held-out windows)."""
    if len(windows) == 0:
        return windows, windows
    dur = windows[:, 1] - windows[:, 0]
    after = np.cumsum(dur[::-1])[::-1]  # duration from each window's start to the end of the last
    target = fraction * float(dur.sum())
    k = int(np.flatnonzero(after >= target)[-1])  # the window the cut falls in
    cut = windows[k, 1] - (target - (after[k] - dur[k]))
    fit = np.concatenate([windows[:k], [[windows[k, 0], cut]]])
    held = np.concatenate([[[cut, windows[k, 1]]], windows[k + 1 :]])
    return fit[fit[:, 1] > fit[:, 0]], held[held[:, 1] > held[:, 0]]


def extend_uncut(windows: FloatArray, commanded: FloatArray, extended: FloatArray) -> FloatArray:
    """``windows`` (a part of ``commanded``) with each window that ends where a commanded window
    ends taken on to the end of its ``extended`` counterpart (same rows as ``commanded``)."""
    out = np.array(windows, dtype=np.float64, copy=True).reshape(-1, 2)
    k = np.searchsorted(commanded[:, 1], out[:, 1])
    k = np.clip(k, 0, len(commanded) - 1)
    uncut = commanded[k, 1] == out[:, 1]
    out[uncut, 1] = extended[k[uncut], 1]
    return out


def chunk_windows(windows: FloatArray, horizon: float) -> FloatArray:
    """``windows`` (m, 2) cut into consecutive pieces of at most ``horizon`` s."""
    out = []
    for a, b in windows:  # windows, not samples
        n = max(int(np.ceil((b - a) / horizon - 1e-9)), 1)
        edges = np.linspace(a, b, n + 1)
        out.append(np.stack([edges[:-1], edges[1:]], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 2))
