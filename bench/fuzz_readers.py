"""Long fuzzing run of the readers: N mutated inputs per target, only documented errors may come out.

Targets (see ``tests/io/fuzzing.py``): ``trajectory`` (read_trajectory on TUM / EuRoC / KITTI),
``logs`` (open_log, every message decoded, log_summary, poses and TF chains, on MCAP chunked /
unchunked / compressed, ROS 1 bags, ROS 2 sqlite3 and mcap storage), ``images`` (decode_image
on raw, PNG / JPEG and compressedDepth payloads with wrong fields) and ``yaml`` (load_yaml and
the parameter loaders on every parameter class).

    .venv/bin/python bench/fuzz_readers.py [--n 100000] [--targets logs,images] [--seed 0]

Each target first truncates every seed at every record boundary (``--exhaustive`` adds every
lie of every length field), then runs a seeded random mutator until N inputs. The address
space is capped at its size plus ``--mem-gb`` GiB, so that a reader allocating gigabytes for
a lying length fails visibly, and an input running longer than ``--timeout`` s counts as a
hang. Prints per target: inputs, documented errors (rejected), accepted inputs, undocumented
exceptions (the first ``--show`` with their traceback) and inputs per second; exits 1 when
any undocumented exception occurred.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import random  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
import warnings  # noqa: E402
import zlib  # noqa: E402
from pathlib import Path  # noqa: E402
from types import FrameType  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.io import fuzzing  # noqa: E402


class Hang(Exception):
    """An input that ran longer than the timeout."""


def _alarm(signum: int, frame: FrameType | None) -> None:
    raise Hang("input ran longer than the timeout")


def run_target(target: fuzzing.Target, n: int, rng: random.Random, exhaustive: bool, show: int, timeout: float,
               report_every: int) -> fuzzing.Tally:
    tally = fuzzing.Tally()
    signatures: dict[str, int] = {}

    def one(seed: fuzzing.Seed, ops: list[fuzzing.Op]) -> None:
        tally.inputs += 1
        try:
            case = fuzzing.apply_ops(seed, ops)
            signal.setitimer(signal.ITIMER_REAL, timeout)
            try:
                outcome = target.run(seed, case)
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            tally.undocumented += 1
            tb = traceback.extract_tb(exc.__traceback__)
            where = f"{Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else "?"
            sig = f"{type(exc).__name__} at {where}: {str(exc)[:80]}"
            signatures[sig] = signatures.get(sig, 0) + 1
            if len(tally.failures) < 50:
                tally.failures.append((seed.name, ops, "".join(traceback.format_exception(exc))))
            if tally.undocumented <= show:
                print(f"  UNDOCUMENTED #{tally.undocumented} on seed {seed.name} ops {ops}:", flush=True)
                print("    " + "".join(traceback.format_exception(exc)).replace("\n", "\n    "), flush=True)
            return
        if outcome == fuzzing.ACCEPTED:
            tally.accepted += 1
        else:
            tally.rejected += 1

    t0 = time.monotonic()
    fixed = [(s, ops) for s in target.seeds for ops in fuzzing.exhaustive_cases(s)
             if exhaustive or ops[0][0] != "lie"]
    for seed, ops in fixed[:n]:
        one(seed, ops)
    while tally.inputs < n:
        seed = target.seeds[rng.randrange(len(target.seeds))]
        one(seed, fuzzing.random_ops(rng, seed))
        if report_every and tally.inputs % report_every == 0:
            rate = tally.inputs / (time.monotonic() - t0)
            print(f"  {target.name}: {tally.inputs}/{n} inputs, {tally.undocumented} undocumented, {rate:.0f}/s",
                  flush=True)
    for sig, count in sorted(signatures.items(), key=lambda kv: -kv[1]):
        print(f"  {count:7d} x {sig}", flush=True)
    return tally


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100_000, help="inputs per target")
    ap.add_argument("--targets", default="trajectory,logs,images,yaml", help="comma-separated targets")
    ap.add_argument("--seed", type=int, default=0, help="seed of the mutator")
    ap.add_argument("--exhaustive", action="store_true", help="also every lie of every length field first")
    ap.add_argument("--show", type=int, default=3, help="undocumented exceptions printed per target")
    ap.add_argument("--timeout", type=float, default=20.0, help="seconds after which an input counts as a hang")
    ap.add_argument("--mem-gb", type=float, default=2.0, help="address space allowed above the start, GiB")
    args = ap.parse_args()

    import cv2

    cv2.setNumThreads(1)
    warnings.simplefilter("ignore")  # readers may warn on damaged input; only exceptions count
    signal.signal(signal.SIGALRM, _alarm)
    names = [t.strip() for t in args.targets.split(",") if t.strip()]
    failed = False
    with fuzzing.scratch_dir("fuzz_readers_") as tmp:
        targets = fuzzing.make_targets(tmp, names)
        results: list[tuple[str, fuzzing.Tally, float]] = []
        with fuzzing.memory_ceiling(int(args.mem_gb * (1 << 30))):
            for name in names:
                target = targets[name]
                print(f"{name}: {len(target.seeds)} seeds", flush=True)
                rng = random.Random(args.seed * 1_000_003 + zlib.crc32(name.encode()))
                t0 = time.monotonic()
                tally = run_target(target, args.n, rng, args.exhaustive, args.show, args.timeout,
                                   max(args.n // 10, 1))
                results.append((name, tally, time.monotonic() - t0))
                failed |= tally.undocumented > 0
        print()
        print(f"{'target':12s} {'inputs':>9s} {'rejected':>9s} {'accepted':>9s} {'undocumented':>13s} {'inputs/s':>9s}")
        for name, tally, wall in results:
            print(f"{name:12s} {tally.inputs:9d} {tally.rejected:9d} {tally.accepted:9d} {tally.undocumented:13d}"
                  f" {tally.inputs / wall:9.0f}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
