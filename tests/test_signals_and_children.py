"""Signals and child processes, from a hostile run: each command stopped by a signal ends cleanly.

Cleanly: at most one line on stderr (ours: "sipfbm: aborted", exit status 2), no traceback, the previous
output byte for byte as it was, no temporary file, and no process the command started left alive (found by a
marker in their environment, :mod:`process_watch`). Each test drives a real ``sipfbm`` process with
``os.kill``; each waits for the point of the command it wants to hit (a child started, a solver loaded, a
first file written), so that the signal lands inside the command and not in its start-up. The MP4 (ffmpeg)
cases are in ``tests/viz/test_video_children.py``.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from process_watch import MARK, START_WITHIN_S, Command, maps_contain, survivors

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="drives processes through /proc")


def snapshot(directory: Path) -> dict[str, bytes]:
    """Every file under ``directory`` (hidden ones included): ``{relative path: bytes}``."""
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def aborted(cmd: Command, status: int, line: str = "sipfbm: aborted") -> None:
    """The command ended by our abort: status 2 and ``line`` alone on stderr (click's blank line aside)."""
    assert (status, cmd.stderr_lines()) == (2, [line]), cmd.stderr()


# ------------------------------------------------------------ 1: CasADi's own line beside ours
def test_ctrl_c_in_the_plan_solver_is_our_one_line_and_keeps_the_old_plan(tmp_path):
    """CasADi catches the KeyboardInterrupt of a Ctrl-C in IPOPT, prints its own warning and returns a failed
    status (was: that warning, then "no plan ... IPOPT status NonIpopt_Exception_Thrown")."""
    pytest.importorskip("casadi", reason="the [optimal] extra (CasADi) is not installed")
    out = tmp_path / "out"
    out.mkdir()
    (out / "x.npz").write_bytes(b"the previous plan")
    before = snapshot(out)
    cmd = Command(["plan", "127,127", "137,127", "-o", str(out / "x.npz")], tmp_path)
    cmd.wait_for(lambda: maps_contain(cmd.pid, "nlpsol_ipopt"), "IPOPT loaded")  # the NLP is built; it solves next
    time.sleep(1.5)  # into the solve (about 3 s of iterations here, more on a loaded machine)
    assert cmd.signal(signal.SIGINT) == 1, "the plan was done before the signal"
    aborted(cmd, cmd.finish())
    assert snapshot(out) == before


# ------------------------------------------------------------ 2: a burst of signals, the whole process group
def test_a_burst_of_ctrl_c_stops_a_benchmark_once_without_tracebacks(tmp_path):
    """Was: "Exception ignored in: <module 'threading'>" tracebacks (a later Ctrl-C in the thread pool's join at
    exit) and exit by SIGINT."""
    out = tmp_path / "bench"
    cmd = Command(["benchmark", "--runs-per-criterion", "40", "-o", str(out)], tmp_path)
    cmd.wait_for(lambda: (out / "plan.json").exists(), "the benchmark's plan written")  # the runs have begun
    assert cmd.signal(signal.SIGINT, count=20, every_s=0.005) >= 1, "the benchmark was done before the signals"
    aborted(cmd, cmd.finish())
    assert cmd.survivors() == {}


def _previous_run(out: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "sipfbm.cli", "simulate", "--t-final", "0.2", "--no-figures",
                           "--out", str(out)], capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("sig, burst, group, line", [
    (signal.SIGINT, 20, True, "sipfbm: aborted"),  # the terminal's Ctrl-C, hammered: every process of the group
    (signal.SIGTERM, 1, True, "sipfbm: aborted by SIGTERM"),  # `kill -TERM -PGID`
    (signal.SIGTERM, 1, False, "sipfbm: aborted by SIGTERM"),  # `kill PID`: was killed at once, children left
], ids=["ctrl-c-burst-to-group", "sigterm-to-group", "sigterm"])
def test_a_signal_during_simulate_is_one_line_and_no_child_is_left(tmp_path, sig, burst, group, line):
    """Was: the painter child's own traceback ("Process sipfbm-painter: Traceback ... KeyboardInterrupt"),
    "Exception ignored in: <function ObjectRef.__del__>", or (SIGTERM) no clean-up at all."""
    out = tmp_path / "run"
    _previous_run(out)
    before = snapshot(out)
    cmd = Command(["simulate", "--t-final", "0.5", "--out", str(out)], tmp_path)
    cmd.wait_for(cmd.children, "the painter child")  # started in the command, before the run
    assert cmd.signal(sig, count=burst, group=group) >= 1, "the simulation was done before the signal"
    aborted(cmd, cmd.finish(), line)
    assert cmd.survivors() == {}
    assert snapshot(out) == before


# ------------------------------------------------------------ 3: children die with their parent, SIGKILL included
_PAINTER_PARENT = textwrap.dedent("""
    import sys, time
    from sipfbm.analysis.painter import Painter

    class Blocks:  # unpickled by the child: it waits there as long as a long drawing would
        def __reduce__(self):
            return (time.sleep, (600,))

    painter = Painter()
    painter._conn.send((Blocks(), None))
    print(painter._child.pid, flush=True)
    time.sleep(600)
""")


def test_the_painter_child_dies_with_its_parent_killed_by_sigkill(tmp_path):
    """A parent killed while its painter child works (imports matplotlib, draws) cannot end it; the kernel does
    (was: the child went on for as long as its work took; here it would be 600 s)."""
    script = tmp_path / "parent.py"
    script.write_text(_PAINTER_PARENT)
    marker = "painter-" + os.urandom(8).hex()
    env = dict(os.environ, **{MARK: marker})
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env,
                              start_new_session=True)
    try:
        assert select.select([parent.stdout], [], [], START_WITHIN_S)[0], "the parent did not start its painter"
        child = int(parent.stdout.readline())
        time.sleep(0.5)  # the child is in its work (unpickling the job)
        assert os.path.exists(f"/proc/{child}")
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=30)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        parent.stdout.close()
    assert survivors(marker) == {}


# ------------------------------------------------------------ the CLI's handler, in this process
@pytest.fixture
def handlers_back():
    """The signal handlers of this process as they were, whatever the test left."""
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    yield
    for sig, handler in before.items():
        signal.signal(sig, handler)


def test_an_interrupt_swallowed_in_a_finalizer_is_raised_again_and_not_printed(handlers_back, capfd):
    """Python only prints an exception raised in a ``__del__`` ("Exception ignored in: <function ObjectRef.__del__
    ...>", numba's): the first signal would be lost, and the later ones are ignored."""
    from sipfbm.realtime.scheduling import abort_on_signals

    class SignalledInItsFinalizer:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)  # the handler runs here, in the finalizer

    with pytest.raises(KeyboardInterrupt):
        with abort_on_signals() as signals:
            obj = SignalledInItsFinalizer()
            del obj
            time.sleep(30)  # interrupted again at once
    assert signals.first == signal.SIGINT and "Exception ignored" not in capfd.readouterr().err
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # until the process exits


def test_the_signals_stay_ignored_after_a_run_inside_the_command_stopped_on_one(handlers_back):
    """``sipfbm run`` stops on its own signals inside the command's handler; after it the later signals of a burst
    stay ignored (the command's handler, which saw none, must not give Python's back: the exit would die of them)."""
    from sipfbm.realtime.scheduling import abort_on_signals, stop_on_signals

    with abort_on_signals() as command:
        with stop_on_signals(ignore_after_a_signal=True) as run:
            os.kill(os.getpid(), signal.SIGINT)
    assert run.reason == "stopped by SIGINT" and command.first is None
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    with abort_on_signals():
        pass
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # nothing came: the handler found is given back
