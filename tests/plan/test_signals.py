"""The JIT build in a child process: stopped by Ctrl-C / SIGTERM with its compiler."""

from __future__ import annotations

from pathlib import Path


def test_a_child_build_is_stopped_by_a_signal_with_its_whole_session(tmp_path: Path) -> None:
    """The JIT build runs in a child (casadi's gcc ignores Ctrl-C in its caller); a signal to the
    parent kills the child's session, compiler included, and its temporary files are the caller's."""
    import signal
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent(
        f"""
        import os, subprocess, sys, time
        from pathlib import Path
        from mavtool.plan.signals import run_in_child

        def work() -> int:
            Path("half.o").write_bytes(b"x")
            # a grandchild as gcc is: started by the child, in its session
            p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
            Path("grandchild.pid").write_text(str(p.pid))
            time.sleep(60)
            return 0

        print("ready", flush=True)
        try:
            run_in_child(work, Path({str(tmp_path)!r}))
        except KeyboardInterrupt:
            print("interrupted", flush=True)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    pid_file = tmp_path / "grandchild.pid"
    for _ in range(3000):
        if pid_file.exists() and pid_file.read_text():
            break
        __import__("time").sleep(0.01)
    grandchild = int(pid_file.read_text())
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert out.strip() == "interrupted" and proc.returncode == 0
    # the grandchild is gone (killed with the session; at most a zombie awaiting its reaper)
    try:
        state = Path(f"/proc/{grandchild}/stat").read_text().split()[2]
    except FileNotFoundError:
        state = "gone"
    assert state in ("gone", "Z", "X"), state
    assert (tmp_path / "half.o").exists()  # the caller removes the build folder


def test_a_child_build_reports_its_exit_code(tmp_path: Path) -> None:
    from mavtool.plan.signals import run_in_child

    assert run_in_child(lambda: 0, tmp_path) == 0
    assert run_in_child(lambda: 2, tmp_path) == 2
    assert run_in_child(lambda: 1 // 0, tmp_path) == 1  # an exception in the child is a failed build
