"""The ``mavtool`` program (console script and ``python -m mavtool``).

The signal handlers come first, before click and the rest of the command line are
imported, so that a Ctrl-C or SIGTERM at start-up also exits with 130 / 143 and one line.
"""

from __future__ import annotations

import os
import sys

# mavtool's matrices are small (the VIO's <= 100 x 100): OpenBLAS threads cost more than they
# give there (mavtool vio on 2 cores: filter median 22 ms with threads, 6 ms without). Before
# numpy is imported; a value the user set is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def main() -> None:
    from mavtool import interrupt
    from mavtool.errors import EXIT_INTERRUPTED, EXIT_TERMINATED, Terminated

    interrupt.install()
    try:
        from mavtool.cli import main as cli_main
    except KeyboardInterrupt as exc:
        code = EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED
        print("\nmavtool: terminated" if code == EXIT_TERMINATED else "\nmavtool: interrupted", file=sys.stderr, flush=True)
        os._exit(code)
    cli_main()


if __name__ == "__main__":
    main()
