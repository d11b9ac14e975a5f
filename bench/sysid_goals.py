"""The identification goals of issue 18, checked from the CLI (docs/methods.md §2.5).

For each seed S and channel C in (vz, phi, theta, wz) it writes a train and a test log with
``mavtool synth sysid --channel C --seed S --delay-ms 60`` (test: seed S + 1000), runs
``mavtool sysid TRAIN --validate TEST --json`` with the command scaling of the truth sidecar,
and compares with the truth (``<log>.truth.json``). Goals:

- per channel from its own logs: K and tau within 3 %, the delay within 10 ms, the other three
  channels reported not identified (null), validation R^2 >= 0.9 on the channel;
- all four train logs in one run (validated on the four test logs): every K, tau within 3 %;
- drag from ``synth sysid --channel all``: A_x, A_y within 5 %.

The yaw-rate loop's truth is read from the sidecar (K_wz / tau_wz under ``params``, ``model``,
``yaw_rate`` or ``yaw``); when the generator flies no yaw-rate lag (``dpsi/dt = wz_d``) the goal is K_wz = 1
and tau_wz not identified (at its fit bound).

Usage::

    python bench/sysid_goals.py [--seeds 1 2 3] [--channels vz phi theta wz] [--out DIR]

Prints a table (one row per check) and exits 1 when a goal is missed. About 10 s per seed and channel.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

CHANNELS = ("vz", "phi", "theta", "wz")
PARAMS = {"vz": ("K_vz", "tau_vz"), "phi": ("K_phi", "tau_phi"), "theta": ("K_theta", "tau_theta"), "wz": ("K_wz", "tau_wz")}
FIELDS = {"K_vz": "k_vz", "tau_vz": "tau_vz", "K_phi": "k_phi", "tau_phi": "tau_phi", "K_theta": "k_theta",
          "tau_theta": "tau_theta", "A_x": "a_x", "A_y": "a_y", "K_wz": "k_wz", "tau_wz": "tau_wz"}
REL_GAIN_TAU, ABS_DELAY, MIN_R2, REL_DRAG = 0.03, 0.010, 0.9, 0.05


def mavtool(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "mavtool", *args], capture_output=True, text=True, env=env, check=False)


def synth(out: Path, channel: str, seed: int, delay_ms: float | None) -> dict[str, Any]:
    args = ["synth", "sysid", "--out", str(out), "--seed", str(seed), "--channel", channel, "--quiet"]
    if delay_ms is not None:
        args += ["--delay-ms", f"{delay_ms:g}"]
    r = mavtool(*args)
    if r.returncode != 0:
        raise SystemExit(f"synth failed ({' '.join(args)}): {r.stderr.strip()}")
    truth: dict[str, Any] = json.loads(Path(f"{out}.truth.json").read_text())
    return truth


def truth_value(truth: dict[str, Any], name: str) -> float | None:
    """A model value of the truth sidecar by its Table A-3 name or BebopParams field, or None."""
    for section in ("params", "model", "yaw_rate", "yaw"):
        sec = truth.get(section) or {}
        for key in (name, FIELDS.get(name, name)):
            if isinstance(sec, dict) and key in sec:
                return float(sec[key])
    return None


def truth_delay(truth: dict[str, Any], channel: str) -> float | None:
    v = truth_value(truth, f"delay_{channel}")
    return v


def scaling_args(truth: dict[str, Any]) -> list[str]:
    """The sysid options that say what the generator's command of 1 meant."""
    sc = truth.get("command_scaling") or truth.get("input_limits")
    if isinstance(sc, dict) and "max_tilt_deg" in sc:
        return ["--max-tilt-deg", f"{sc['max_tilt_deg']!r}", "--max-vz", f"{sc['max_vz']!r}",
                "--max-yaw-rate-deg", f"{sc['max_yaw_rate_deg']!r}"]
    u = truth.get("u_max")
    if isinstance(u, list) and len(u) == 4:
        return ["--max-tilt-deg", repr(math.degrees(u[0])), "--max-vz", repr(float(u[2])),
                "--max-yaw-rate-deg", repr(math.degrees(u[3]))]
    return []


def sysid(train: list[Path], test: list[Path], js: Path, extra: list[str]) -> dict[str, Any]:
    args = ["sysid", *map(str, train)]
    for t in test:
        args += ["--validate", str(t)]
    r = mavtool(*args, "--json", str(js), *extra)
    if r.returncode != 0:
        raise SystemExit(f"sysid failed ({' '.join(args)}): {r.stderr.strip()}")
    doc: dict[str, Any] = json.loads(js.read_text())
    return doc


Row = tuple[str, str, str, str, bool]


def rel(got: float | None, want: float) -> float:
    return math.inf if got is None else abs(got / want - 1.0)


def check_channel(seed: int, ch: str, d: dict[str, Any], truth: dict[str, Any]) -> list[Row]:
    rows: list[Row] = []
    k, tau = PARAMS[ch]
    for name in (k, tau):
        want = truth_value(truth, name)
        got = d["params"].get(name)
        if want is None and ch == "wz":  # no yaw-rate loop in the generator: dpsi/dt = wz_d
            want = 1.0 if name == k else None
        if want is None:
            rows.append((f"s{seed} {ch}", name, f"{got}", "not identified (no lag flown)", got is None))
        else:
            e = rel(got, want)
            rows.append((f"s{seed} {ch}", name, f"{got:.5g}" if got is not None else "null", f"{want:.4g} +-3 %", e <= REL_GAIN_TAU))
    dw = truth_delay(truth, ch)
    dg = d["delay_s"].get(ch)
    ok = dw is not None and dg is not None and abs(dg - dw) <= ABS_DELAY
    rows.append((f"s{seed} {ch}", f"delay_{ch}", f"{dg}", f"{dw} +-10 ms", ok))
    others = [c for c in CHANNELS if c != ch]
    leaked = [n for c in others for n in PARAMS[c] if d["params"].get(n) is not None]
    leaked += [f"delay_{c}" for c in others if d["delay_s"].get(c) is not None]
    rows.append((f"s{seed} {ch}", "others not identified", ", ".join(leaked) or "none", "none", not leaked))
    r2 = d["validation"].get(ch, {}).get("r2")
    rows.append((f"s{seed} {ch}", "validation R^2", f"{r2}", ">= 0.9", r2 is not None and r2 >= MIN_R2))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--channels", nargs="+", default=list(CHANNELS), choices=CHANNELS)
    ap.add_argument("--delay-ms", type=float, default=60.0)
    ap.add_argument("--out", type=Path, default=None, help="Keep the logs and JSON here (default: a temporary folder).")
    a = ap.parse_args()
    work = a.out or Path(tempfile.mkdtemp(prefix="sysid_goals_"))
    work.mkdir(parents=True, exist_ok=True)
    rows: list[Row] = []
    for seed in a.seeds:
        train, test, truths = [], [], {}
        for ch in a.channels:
            tr, te = work / f"{ch}_s{seed}_train.mcap", work / f"{ch}_s{seed}_test.mcap"
            truths[ch] = synth(tr, ch, seed, a.delay_ms)
            synth(te, ch, seed + 1000, a.delay_ms)
            d = sysid([tr], [te], work / f"{ch}_s{seed}.json", scaling_args(truths[ch]))
            rows += check_channel(seed, ch, d, truths[ch])
            train.append(tr)
            test.append(te)
        d_all = sysid(train, test, work / f"all_s{seed}.json", scaling_args(truths[a.channels[0]]))
        for ch in a.channels:
            for name in PARAMS[ch]:
                want = truth_value(truths[ch], name)
                if want is None:
                    continue
                got = d_all["params"].get(name)
                rows.append((f"s{seed} joint", name, f"{got}", f"{want:.4g} +-3 %", rel(got, want) <= REL_GAIN_TAU))
        drag_log = work / f"all_s{seed}.mcap"
        t_all = synth(drag_log, "all", seed, None)
        d_drag = sysid([drag_log], [], work / f"drag_s{seed}.json", scaling_args(t_all))
        for name in ("A_x", "A_y"):
            want = truth_value(t_all, name)
            got = d_drag["params"].get(name)
            rows.append((f"s{seed} drag", name, f"{got}", f"{want} +-5 %", want is not None and rel(got, want) <= REL_DRAG))
    w = [max(len(r[i]) for r in rows) for i in range(4)]
    print(f"{'run':<{w[0]}}  {'check':<{w[1]}}  {'got':<{w[2]}}  {'goal':<{w[3]}}  ok")
    for r in rows:
        print(f"{r[0]:<{w[0]}}  {r[1]:<{w[1]}}  {r[2]:<{w[2]}}  {r[3]:<{w[3]}}  {'yes' if r[4] else 'MISSED'}")
    missed = sum(not r[4] for r in rows)
    print(f"{len(rows) - missed}/{len(rows)} checks met; logs and JSON in {work}")
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
