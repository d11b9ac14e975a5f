"""The chance-constrained MPC of paper Eq. 7 / thesis Eq. 6-1 as a casadi NLP.

Decision variables, interleaved stage by stage as fatrop's structure detection needs them:
``w = [x_0, e_0, x_1, e_1, ..., x_{N-1}, e_{N-1}, x_N, s_N]`` with the extended stage input
``e_k = [u_k (4), s_obs_k (n_obs), s_fov_k (1)]``: the slacks of the constraints on
``x_k`` are carried by the same stage (``s_N`` for the terminal state).

Constraints, per stage in the order fatrop wants: the gap ``x_{k+1} - F(x_k, u_k) = 0``
(RK4 over dt), then (stage 0) ``x_0 = x_hat``, then the path constraints of stage k:
input bounds, slacks >= 0, and for k >= 1 the linearised chance constraint per obstacle
(:mod:`mavtool.plan.chance`) ``||z|| - 1 - kappa sqrt(z^T M z) / ||z|| + s_obs >= 0`` with
``z = Omega^(1/2) (p_k - p_o,k)``, ``M = Omega^(1/2) (Sigma_k + Sigma_o,k) Omega^(1/2)``,
and the FOV half-spaces plus the workspace box ``A p_k - b <= s_fov``, ``lo - p_k <= s_fov``,
``p_k - hi <= s_fov``.
Every bound is written as a constraint (no lbx/ubx), as the fatrop interface expects.

Parameters (one vector ``P``, see :class:`MpcLayout`): x_hat, goal, goal scale, the five
FOV half-spaces of the current camera pose, the workspace box, and per stage 1..N: psi_bar_k and per
obstacle p_o,k, Omega^(1/2) (6 unique entries), M (6 unique entries).

Costs as in :class:`mavtool.plan.params.MpcParams`. ``Sigma_k`` (EKF propagation, Eq. 17)
and ``psi_bar_k`` come from the previous solution (:mod:`mavtool.plan.planner`), so they
are parameters, not decision variables.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mavtool.errors import ParamError
from mavtool.geometry import FloatArray
from mavtool.plan.casadi_model import casadi_functions
from mavtool.plan.jit_cache import jit_solver
from mavtool.plan.params import SOLVERS, MpcParams
from mavtool.plan.signals import held_signals
from mavtool.vehicle.dynamics import NU, NX
from mavtool.vehicle.params import BebopParams, check_rk4_step

_SYM = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
N_FOV = 5


def sym6(M: FloatArray) -> FloatArray:
    """(..., 3, 3) symmetric -> (..., 6) unique entries (xx, xy, xz, yy, yz, zz)."""
    return np.stack([M[..., i, j] for i, j in _SYM], axis=-1)


@dataclass(frozen=True)
class MpcLayout:
    """Sizes and offsets of the decision vector and the parameter vector."""

    n_steps: int
    n_obs: int

    @property
    def ne(self) -> int:
        return NU + self.n_obs + 1

    @property
    def n_stage_par(self) -> int:
        return 1 + self.n_obs * 15

    @property
    def n_par(self) -> int:
        return NX + 3 + 1 + N_FOV * 4 + 6 + self.n_steps * self.n_stage_par

    @property
    def n_w(self) -> int:
        return (self.n_steps + 1) * NX + self.n_steps * self.ne + self.n_obs + 1

    def x_index(self, k: int) -> int:
        return k * (NX + self.ne)

    def e_index(self, k: int) -> int:
        return k * (NX + self.ne) + NX

    def unpack(self, w: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """w -> states (N+1, 9), inputs (N, 4), slacks (N+1, n_obs + 1) (stage 0's unused)."""
        w = np.asarray(w, dtype=np.float64).ravel()
        N, ne = self.n_steps, self.ne
        body = w[: N * (NX + ne)].reshape(N, NX + ne)
        xs = np.vstack([body[:, :NX], w[N * (NX + ne) : N * (NX + ne) + NX]])
        us = body[:, NX : NX + NU]
        slacks = np.vstack([body[:, NX + NU :], w[N * (NX + ne) + NX :]])
        return xs, us, slacks

    def pack(self, xs: FloatArray, us: FloatArray, slacks: FloatArray | None = None) -> FloatArray:
        N = self.n_steps
        if slacks is None:
            slacks = np.zeros((N + 1, self.n_obs + 1))
        body = np.hstack([xs[:N], us, slacks[:N]])
        return np.concatenate([body.ravel(), xs[N], slacks[N]])


@dataclass(frozen=True)
class StageData:
    """Numeric parameters of one MPC problem.

    Attributes:
        x_hat: (9,) current state estimate.
        goal: (3,) goal position (m, W).
        fov_A, fov_b: (5, 3), (5,) FOV half-spaces in W (``A p <= b``).
        psi_bar: (N,) desired yaw at stages 1..N (rad).
        p_obs: (N, n_obs, 3) predicted obstacle centres at stages 1..N (m, W).
        omega_half: (N, n_obs, 3, 3) Omega^(1/2) (1/m).
        sigma_sum: (N, n_obs, 3, 3) Sigma_k + Sigma_o,k (m^2).
        box_lo, box_hi: (3,) workspace box (m, W): floor, ceiling, walls (soft, FOV slack).
    """

    x_hat: FloatArray
    goal: FloatArray
    fov_A: FloatArray
    fov_b: FloatArray
    psi_bar: FloatArray
    p_obs: FloatArray
    omega_half: FloatArray
    sigma_sum: FloatArray
    box_lo: FloatArray
    box_hi: FloatArray


@dataclass(frozen=True)
class MpcResult:
    """One solve: trajectory, inputs, slacks, cost, status and wall time."""

    xs: FloatArray
    us: FloatArray
    slacks: FloatArray
    w: FloatArray
    cost: float
    success: bool
    status: str
    iterations: int
    solve_s: float


class CcMpc:
    """The NLP of Eq. 7 built once; :meth:`solve` for each new set of parameters.

    ``solver`` 'fatrop' (stage-structured interior point, default) or 'ipopt' (reference).
    Every casadi call runs under :func:`mavtool.plan.signals.held_signals`: Ctrl-C or SIGTERM
    during a build or a solve is raised when casadi returns, never taken for a failed solve.

    Raises:
        ParamError: an unknown solver, or an MPC step ``dt`` that RK4 cannot integrate stably
            for the model (:func:`mavtool.vehicle.params.check_rk4_step`).
    """

    def __init__(self, params: MpcParams | None = None, model: BebopParams | None = None, solver: str | None = None) -> None:
        params = params or MpcParams()
        self.params = params
        self.model = model or BebopParams()
        self.solver_name = solver or params.solver
        if self.solver_name not in SOLVERS:
            raise ParamError("solver", self.solver_name, "must be one of " + ", ".join(repr(s) for s in SOLVERS))
        check_rk4_step(self.model, params.dt, "dt")
        self.layout = MpcLayout(params.n_steps, params.n_obstacles)
        with held_signals(capture_stderr=not params.jit):  # a JIT build prints its progress
            self._build()

    # -- building -----------------------------------------------------------------------
    def _build(self) -> None:
        import casadi as ca

        prm, L = self.params, self.layout
        N, n_obs = L.n_steps, L.n_obs
        _, F, _ = casadi_functions(self.model, prm.dt)
        P = ca.SX.sym("P", L.n_par)
        x_hat = P[0:NX]
        goal = P[NX : NX + 3]
        goal_scale = P[NX + 3]
        o = NX + 4
        fov_A = ca.reshape(P[o : o + 3 * N_FOV], N_FOV, 3)  # column-major: row i = A[i, :]
        fov_b = P[o + 3 * N_FOV : o + 4 * N_FOV]
        o += 4 * N_FOV
        box_lo, box_hi = P[o : o + 3], P[o + 3 : o + 6]
        o += 6
        stage_par = [P[o + k * L.n_stage_par : o + (k + 1) * L.n_stage_par] for k in range(N)]

        xs = [ca.SX.sym(f"x{k}", NX) for k in range(N + 1)]
        es = [ca.SX.sym(f"e{k}", L.ne) for k in range(N)]
        s_N = ca.SX.sym("sN", n_obs + 1)
        u_max = np.array(prm.u_max)
        kappa = prm.chance_gain
        q_u = np.array(prm.q_u) / u_max**2

        def sym_from6(v: Any) -> Any:
            return ca.vertcat(
                ca.horzcat(v[0], v[1], v[2]), ca.horzcat(v[1], v[3], v[4]), ca.horzcat(v[2], v[4], v[5])
            )

        def state_terms(x: Any, slack: Any, sp: Any) -> tuple[Any, list[Any], list[float], list[float]]:
            """Cost and constraints on a state x_k (k >= 1) with its slacks and stage parameters."""
            p, v = x[0:3], x[3:6]
            cost = 0
            g: list[Any] = []
            lb: list[float] = []
            ub: list[float] = []
            for j in range(n_obs):
                b = 1 + 15 * j
                p_o = sp[b : b + 3]
                Oh = sym_from6(sp[b + 3 : b + 9])
                M = sym_from6(sp[b + 9 : b + 15])
                d = p - p_o
                z = ca.mtimes(Oh, d)
                nz = ca.sqrt(ca.dot(z, z) + 1e-9)
                std = ca.sqrt(ca.dot(z, ca.mtimes(M, z)) + 1e-12) / nz
                g.append(nz - 1.0 - kappa * std + slack[j])
                lb.append(0.0)
                ub.append(ca.inf)
                dist = ca.sqrt(ca.dot(d, d) + 1e-9)
                cost += prm.q_obs * 0.5 * (1.0 - ca.tanh(0.5 * prm.lambda_obs * (dist - prm.r_obs)))
                cost += prm.w_slack_obs * slack[j]
            if prm.fov_constraint:
                g.append(ca.mtimes(fov_A, p) - fov_b - slack[n_obs])
                lb += [-ca.inf] * N_FOV
                ub += [0.0] * N_FOV
            g.append(ca.vertcat(box_lo - p, p - box_hi) - slack[n_obs])
            lb += [-ca.inf] * 6
            ub += [0.0] * 6
            cost += prm.w_slack_fov * slack[n_obs]
            speed = ca.sqrt(ca.dot(v, v) + 1e-6)
            cost += prm.q_vel * 0.5 * (1.0 + ca.tanh(0.5 * (speed - prm.v_max) / prm.lambda_vel))
            cost += prm.q_yaw * (x[8] - sp[0]) ** 2
            return cost, g, lb, ub

        w: list[Any] = []
        g: list[Any] = []
        lbg: list[float] = []
        ubg: list[float] = []
        eq: list[bool] = []
        J: Any = 0

        def add(expr: Any, lo: list[float], hi: list[float]) -> None:
            g.append(expr)
            lbg.extend(lo)
            ubg.extend(hi)
            eq.extend(bool(a == b) for a, b in zip(lo, hi, strict=True))

        for k in range(N):
            x, e = xs[k], es[k]
            u, slack = e[0:NU], e[NU:]
            w += [x, e]
            add(xs[k + 1] - F(x, u), [0.0] * NX, [0.0] * NX)
            if k == 0:
                add(x - x_hat, [0.0] * NX, [0.0] * NX)
            add(u, list(-u_max), list(u_max))
            add(slack, [0.0] * (n_obs + 1), [ca.inf] * (n_obs + 1))
            J += ca.dot(q_u, u * u)
            if k == 0:
                J += prm.w_slack_obs * ca.sum1(slack)  # unused slacks of x_0: pinned to 0 by cost
            else:
                c, gk, lo, hi = state_terms(x, slack, stage_par[k - 1])
                J += c
                for expr, a, b in zip(gk, *_split(gk, lo, hi), strict=True):
                    add(expr, a, b)
        w += [xs[N], s_N]
        c, gk, lo, hi = state_terms(xs[N], s_N, stage_par[N - 1])
        J += c
        for expr, a, b in zip(gk, *_split(gk, lo, hi), strict=True):
            add(expr, a, b)
        add(s_N, [0.0] * (n_obs + 1), [ca.inf] * (n_obs + 1))
        dg = xs[N][0:3] - goal
        J += prm.q_goal * goal_scale * ca.dot(dg, dg)

        nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": P}
        self._lbg = np.array(lbg, dtype=np.float64)
        self._ubg = np.array(ubg, dtype=np.float64)
        if self.solver_name == "fatrop":
            opts: dict[str, Any] = {
                "structure_detection": "auto",
                "equality": eq,
                "print_time": False,
                "expand": True,
                "fatrop": {"print_level": 0, "tol": prm.tol, "mu_init": prm.mu_init, "max_iter": prm.max_iter},
            }
        else:
            opts = {
                "expand": True,
                "print_time": False,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "tol": prm.tol,
                    "max_iter": prm.max_iter * 3,
                    "mu_init": prm.mu_init,
                    "warm_start_init_point": "no",
                },
            }
        self._solver = jit_solver(nlp, opts, self.solver_name, prm, self.model) if prm.jit else ca.nlpsol(
            "ccmpc", self.solver_name, nlp, opts
        )
        self._cost_fn = ca.Function("J", [nlp["x"], P], [J])

    # -- solving ------------------------------------------------------------------------
    def pack_params(self, d: StageData) -> FloatArray:
        """The parameter vector P for :class:`StageData` (see :class:`MpcLayout`)."""
        L = self.layout
        d_goal = float(np.sum((d.x_hat[:3] - d.goal) ** 2))
        scale = 1.0 / max(np.sqrt(d_goal), self.params.goal_norm_min)
        stage = np.concatenate(
            [
                d.psi_bar[:, None],
                np.concatenate(
                    [d.p_obs, sym6(d.omega_half), sym6(d.omega_half @ d.sigma_sum @ d.omega_half)], axis=-1
                ).reshape(L.n_steps, -1),
            ],
            axis=1,
        )
        return np.concatenate(
            [d.x_hat, d.goal, [scale], np.asarray(d.fov_A).ravel(order="F"), d.fov_b, d.box_lo, d.box_hi, stage.ravel()]
        )

    def solve(self, P: FloatArray, w0: FloatArray) -> MpcResult:
        """Solve for parameters ``P`` from the initial guess ``w0``.

        A failed solve is a result with ``success`` False; an interruption (SIGINT, SIGTERM)
        inside the solver raises KeyboardInterrupt (:class:`~mavtool.errors.Terminated`)
        instead, whatever status casadi reports for it.
        """
        t0 = time.perf_counter()
        with held_signals():  # casadi swallows Ctrl-C / SIGTERM: raised here after the solve
            res = self._solver(x0=w0, p=P, lbg=self._lbg, ubg=self._ubg)
            stats = self._solver.stats()
        dt = time.perf_counter() - t0
        w = np.asarray(res["x"], dtype=np.float64).ravel()
        xs, us, slacks = self.layout.unpack(w)
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(w)))
        return MpcResult(
            xs,
            us,
            slacks,
            w,
            float(res["f"]),
            ok,
            str(stats.get("return_status", "")),
            int(stats.get("iter_count", -1)),
            dt,
        )

    def cost(self, w: FloatArray, P: FloatArray) -> float:
        """The objective at ``w`` for parameters ``P``."""
        with held_signals():
            return float(self._cost_fn(w, P))


def _split(gk: list[Any], lo: list[float], hi: list[float]) -> tuple[list[list[float]], list[list[float]]]:
    """Per-expression bound lists (FOV rows are one 5-vector expression)."""
    los: list[list[float]] = []
    his: list[list[float]] = []
    i = 0
    for expr in gk:
        n = int(expr.numel())
        los.append(lo[i : i + n])
        his.append(hi[i : i + n])
        i += n
    return los, his
