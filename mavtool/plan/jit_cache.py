"""The MPC's solver compiled to machine code (gcc through casadi's JIT) and cached on disk.

The cache (``$XDG_CACHE_HOME/mavtool/plan``, else ``~/.cache/mavtool/plan``) is keyed by the
parameters, the solver, the casadi version and the source of the NLP and of the model, so a
change of any of them compiles anew. The build runs in a child process (casadi calls gcc
through ``system()``); without a working compiler the solver is built without JIT.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import mavtool.vehicle.dynamics
from mavtool.plan.params import MpcParams, PlanParams
from mavtool.plan.signals import held_signals, run_in_child
from mavtool.vehicle.params import BebopParams

_HERE = Path(__file__).resolve().parent
#: the files whose source is part of the cache key: the NLP and the model it integrates
_SOURCES = (_HERE / "mpc.py", _HERE / "casadi_model.py", Path(mavtool.vehicle.dynamics.__file__))


def with_jit(params: PlanParams, jit: bool | None) -> PlanParams:
    """``params`` with ``mpc.jit`` set: as asked, or (None) on when a C compiler (gcc) is on PATH."""
    import shutil

    if jit is None:
        jit = shutil.which("gcc") is not None
    return dataclasses.replace(params, mpc=dataclasses.replace(params.mpc, jit=jit)) if jit != params.mpc.jit else params


def cache_dir() -> Path:
    """The folder of the compiled solvers."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mavtool" / "plan"


def jit_solver(nlp: dict[str, Any], opts: dict[str, Any], solver: str, prm: MpcParams, model: BebopParams) -> Any:
    """The solver with its NLP functions compiled to machine code (gcc via casadi's JIT),
    cached on disk (``~/.cache/mavtool/plan``) keyed by the parameters, the solver, the
    casadi version and the source of the NLP and the model (:data:`_SOURCES`): the first build compiles
    (tens of seconds), later ones load in well under a second."""
    import casadi as ca

    key = hashlib.sha256(
        json.dumps([solver, dataclasses.asdict(prm), dataclasses.asdict(model), getattr(ca, "__version__", "")], sort_keys=True, default=str).encode()
        + b"".join(Path(f).read_bytes() for f in _SOURCES)
    ).hexdigest()[:24]
    path = cache_dir() / f"ccmpc_{solver}_{key}.casadi"
    if path.exists():
        try:
            with held_signals(capture_stderr=False):  # an interruption is not a corrupt entry
                return ca.Function.load(str(path))
        except Exception:  # a corrupt cache entry: rebuild it
            path.unlink(missing_ok=True)
    jit_opts = dict(opts)
    jit_opts.update({"jit": True, "compiler": "shell", "jit_serialize": "embed", "jit_options": {"flags": ["-O1"], "verbose": False}})
    print(f"mavtool: compiling the {solver} MPC with gcc (once for these parameters, about a minute; cached in {path.parent})",
          file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory(prefix="mavtool-jit-") as work:
        def build() -> int:  # in a child process: casadi runs gcc through system()
            try:
                fn = ca.nlpsol("ccmpc", solver, nlp, jit_opts)
            except RuntimeError as exc:
                Path("error.txt").write_text(str(exc).splitlines()[0][:120] if str(exc) else "unknown error")
                return 2
            save_cache_entry(fn, path)
            return 0

        code = run_in_child(build, Path(work))
        error = Path(work, "error.txt").read_text() if Path(work, "error.txt").exists() else f"exit status {code}"
    if code == 0 and path.exists():
        with held_signals(capture_stderr=False):
            return ca.Function.load(str(path))
    # no working compiler (or no cache to hand the build over): solve without machine code
    print(f"mavtool: compiling failed ({error}); solving without JIT", file=sys.stderr)
    return ca.nlpsol("ccmpc", solver, nlp, opts)


def save_cache_entry(fn: Any, path: Path) -> None:
    """Write the casadi Function ``fn`` to ``path`` through a temporary file beside it.

    The temporary file is removed when the write fails or is interrupted (Ctrl-C, SIGTERM),
    so the cache never holds a partial entry or a stray ``.tmp``. A cache that cannot be
    written (read-only home) is skipped with a note: it only costs the next compile.
    """
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with held_signals(capture_stderr=False):
            fn.save(str(tmp))
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        print(f"mavtool: cannot cache the compiled MPC in {path.parent} ({exc.strerror or exc})", file=sys.stderr)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
