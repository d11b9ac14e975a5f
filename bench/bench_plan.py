"""Benchmark of the CC-MPC solvers on one recorded sequence of closed-loop problems.

Records the MPC problems (parameter vector + warm start) of closed-loop ``two-humans``
runs flown with the default solver, then solves every recorded problem with fatrop and
with ipopt, in the same process, from the same initial guess. Prints median and p95 solve
time of each, their ratio (goal: fatrop >= 3x faster than ipopt), the cost agreement
(goal: equal to 1 %) and the real-time factor p95 / dt (goal <= 0.25).

    /tmp/venv/bin/python bench/bench_plan.py [--runs 2] [--scenario two-humans] [--jit]

``--jit`` also times both solvers with their NLP functions compiled by gcc (cached on disk).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--scenario", default="two-humans")
    ap.add_argument("--max-problems", type=int, default=300)
    ap.add_argument("--jit", action="store_true", help="also time the JIT-compiled solvers (gcc, cached)")
    args = ap.parse_args()

    from mavtool.plan.mpc import CcMpc
    from mavtool.plan.params import PlanParams
    from mavtool.plan.simulate import run_batch

    params = PlanParams()
    t0 = time.perf_counter()
    runs = run_batch(args.scenario, list(range(args.runs)), params, "fatrop", keep_problems=True)
    problems = [p for r in runs for p in r.problems][: args.max_problems]
    print(f"recorded {len(problems)} closed-loop problems from {args.runs} {args.scenario} runs in {time.perf_counter() - t0:.1f} s")

    import dataclasses

    solvers = {name: CcMpc(params.mpc, params.model, name) for name in ("fatrop", "ipopt")}
    if args.jit:
        t1 = time.perf_counter()
        jit_mpc = dataclasses.replace(params.mpc, jit=True)
        for name in ("fatrop", "ipopt"):
            solvers[f"{name}+jit"] = CcMpc(jit_mpc, params.model, name)
        print(f"built the JIT-compiled solvers (or loaded them from the cache) in {time.perf_counter() - t1:.1f} s")
    ms: dict[str, list[float]] = {k: [] for k in solvers}
    cost: dict[str, list[float]] = {k: [] for k in solvers}
    ok: dict[str, list[bool]] = {k: [] for k in solvers}
    for P, w0 in problems:  # interleaved so both see the same machine load
        for name, s in solvers.items():
            res = s.solve(P, w0)
            ms[name].append(res.solve_s * 1e3)
            cost[name].append(res.cost)
            ok[name].append(res.success)
    dt_ms = params.mpc.dt * 1e3
    print(f"{'solver':8s} {'median ms':>10s} {'p95 ms':>8s} {'failures':>9s}")
    for name in solvers:
        a = np.array(ms[name])
        print(f"{name:8s} {np.median(a):10.2f} {np.percentile(a, 95):8.2f} {len(a) - int(np.sum(ok[name])):9d}")
    f, i = np.array(ms["fatrop"]), np.array(ms["ipopt"])
    both = np.array(ok["fatrop"]) & np.array(ok["ipopt"])
    cf, ci = np.array(cost["fatrop"])[both], np.array(cost["ipopt"])[both]
    rel = np.abs(cf - ci) / np.maximum(np.abs(ci), 1e-9)
    print(f"speed-up ipopt/fatrop: median {np.median(i) / np.median(f):.2f}x, p95 {np.percentile(i, 95) / np.percentile(f, 95):.2f}x"
          " (goal >= 3x)")
    print(f"cost |fatrop - ipopt| / ipopt over {int(both.sum())} problems both solved: median {np.median(rel):.2e}, "
          f"max {np.max(rel):.2e}, within 1 %: {np.mean(rel <= 0.01) * 100:.1f} %")
    print(f"real-time factor p95 / dt: fatrop {np.percentile(f, 95) / dt_ms:.3f}, ipopt {np.percentile(i, 95) / dt_ms:.3f}"
          " (goal <= 0.25)")
    if args.jit:
        fj, ij = np.array(ms["fatrop+jit"]), np.array(ms["ipopt+jit"])
        okj = np.array(ok["fatrop+jit"]) & np.array(ok["ipopt+jit"]) & np.array(ok["fatrop"])
        relj = np.abs(np.array(cost["fatrop+jit"]) - np.array(cost["ipopt+jit"]))[okj] / np.maximum(
            np.abs(np.array(cost["ipopt+jit"])[okj]), 1e-9)
        relfj = np.abs(np.array(cost["fatrop+jit"]) - np.array(cost["fatrop"]))[okj] / np.maximum(
            np.abs(np.array(cost["fatrop"])[okj]), 1e-9)
        print(f"JIT: speed-up ipopt+jit/fatrop+jit median {np.median(ij) / np.median(fj):.2f}x; "
              f"fatrop/fatrop+jit median {np.median(f) / np.median(fj):.2f}x; "
              f"cost fatrop+jit vs ipopt+jit within 1 %: {np.mean(relj <= 0.01) * 100:.1f} %, "
              f"fatrop+jit vs fatrop max rel diff {np.max(relfj):.1e}")
        print(f"JIT real-time factor p95 / dt: fatrop+jit {np.percentile(fj, 95) / dt_ms:.3f}, "
              f"ipopt+jit {np.percentile(ij, 95) / dt_ms:.3f} (goal <= 0.25)")


if __name__ == "__main__":
    main()
