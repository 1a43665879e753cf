"""Commands run as real processes, signalled, and every process they started found through /proc.

A command is started with a marker in its environment, which each process it starts inherits (ffmpeg, the
painter and its grandchild, Dask's workers), whoever adopts it after its parent dies: the processes holding
the marker are the command's, and none may be left once it is over (:func:`survivors`, which waits a
generous 10 s on a loaded machine before it calls one a survivor).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

#: The environment variable that marks a test's processes.
MARK = "SIPFBM_TEST_PROCESS_MARK"
#: How long a process may take to end after its parent, s (the machine may be loaded).
GONE_WITHIN_S = 10.0
#: How long a command may take to reach the point a test waits for, s.
START_WITHIN_S = 120.0


class Command:
    """``sipfbm ARGS`` in its own session (a process group, like a terminal's job), its output in files.

    Parameters
    ----------
    args : list of str
        The command's arguments (after ``sipfbm``).
    cwd : Path
        Its working directory (its output files go there: ``stdout.txt``, ``stderr.txt``).
    """

    def __init__(self, args: list[str], cwd: Path) -> None:
        self.marker = uuid.uuid4().hex
        self.cwd = Path(cwd)
        self._out = open(self.cwd / "stdout.txt", "wb")
        self._err = open(self.cwd / "stderr.txt", "wb")
        env = dict(os.environ, **{MARK: self.marker})
        self.proc = subprocess.Popen([sys.executable, "-m", "sipfbm.cli", *args], cwd=cwd, env=env,
                                     stdin=subprocess.DEVNULL, stdout=self._out, stderr=self._err,
                                     start_new_session=True)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def children(self) -> dict[int, str]:
        """The command's processes other than itself, alive now: ``{pid: command line}``."""
        return {pid: cmd for pid, cmd in marked(self.marker).items() if pid != self.pid}

    def wait_for(self, ready, what: str, timeout_s: float = START_WITHIN_S):
        """Poll ``ready()`` until it returns something true (returned), or fail naming ``what``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            got = ready()
            if got:
                return got
            if self.proc.poll() is not None:
                raise AssertionError(f"the command ended (status {self.proc.returncode}) before {what}: "
                                     f"{self.stderr()!r}")
            time.sleep(0.02)
        raise AssertionError(f"no {what} within {timeout_s} s")

    def signal(self, sig: int, *, count: int = 1, every_s: float = 0.005, group: bool = False) -> int:
        """Send ``sig`` ``count`` times, ``every_s`` apart, to the command (or its whole process group).

        Returns how many were sent (it stops when the command has ended).
        """
        sent = 0
        while sent < count and self.proc.poll() is None:
            try:
                os.killpg(self.pid, sig) if group else os.kill(self.pid, sig)
            except ProcessLookupError:
                break
            sent += 1
            time.sleep(every_s)
        return sent

    def finish(self, timeout_s: float = 60.0) -> int:
        """The command's exit status (killed, with its process group, if it has not ended in ``timeout_s``)."""
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(self.pid, signal.SIGKILL)
            self.proc.wait()
            raise AssertionError(f"the command did not end within {timeout_s} s of the signal")
        finally:
            self._out.close()
            self._err.close()

    def stderr(self) -> str:
        return (self.cwd / "stderr.txt").read_text(errors="replace")

    def stderr_lines(self) -> list[str]:
        """The command's stderr, blank lines left out (click ends the terminal's "^C" line with one)."""
        return [line for line in self.stderr().splitlines() if line.strip()]

    def survivors(self, within_s: float = GONE_WITHIN_S) -> dict[int, str]:
        """The command's processes still alive ``within_s`` after now (killed then, so that none outlives the test)."""
        return survivors(self.marker, within_s)


def _environ_has(pid: str, needle: bytes) -> bool:
    try:
        with open(f"/proc/{pid}/environ", "rb") as f:
            return needle in f.read().split(b"\0")
    except OSError:  # gone, or a zombie (its environment is no longer readable)
        return False


def marked(marker: str) -> dict[int, str]:
    """The live processes whose environment holds ``MARK=marker``: ``{pid: command line}``."""
    needle = f"{MARK}={marker}".encode()
    found = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        if _environ_has(pid, needle):
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    found[int(pid)] = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
            except OSError:
                pass
    return found


def survivors(marker: str, within_s: float = GONE_WITHIN_S) -> dict[int, str]:
    """The processes marked ``marker`` still alive after up to ``within_s`` s; they are killed before returning."""
    deadline = time.monotonic() + within_s
    alive = marked(marker)
    while alive and time.monotonic() < deadline:
        time.sleep(0.05)
        alive = marked(marker)
    for pid in alive:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return alive


def maps_contain(pid: int, name: str) -> bool:
    """Whether the process ``pid`` has a file whose path contains ``name`` mapped (a shared library loaded)."""
    try:
        with open(f"/proc/{pid}/maps") as f:
            return name in f.read()
    except OSError:
        return False
