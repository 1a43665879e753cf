"""The command's abort: the interrupt the command itself catches is not taken for a swallowed one."""

import gc
import os
import signal
import time

import pytest

from sipfbm.cli import commands
from sipfbm.realtime import scheduling


@pytest.fixture
def sigint_restored():
    """The test process's SIGINT and SIGTERM handlers back as they were (the abort leaves them ignored)."""
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before[0])
        signal.signal(signal.SIGTERM, before[1])


def test_the_clis_own_abort_does_not_raise_the_interrupt_again(monkeypatch, sigint_restored):
    """Was, under a burst of Ctrl-C on a loaded machine: "sipfbm: aborted", then a traceback from the exit.
    The CLI caught the interrupt and freed it while the command still counted as running, so the abort
    took it for one that C code had swallowed and sent the signal again, into the exit."""
    retries = []
    monkeypatch.setattr(scheduling._AbortFlag, "_retry", lambda self: retries.append(self.first))

    def interrupted(**kwargs):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)  # interrupted at once by the abort's handler

    monkeypatch.setattr(commands.cli, "main", interrupted)
    assert commands.main([]) == 2
    gc.collect()
    assert retries == []


def test_an_interrupt_swallowed_while_the_command_runs_is_raised_again(monkeypatch, sigint_restored):
    """The other side of the rule: C code that catches and drops the interrupt does not stop the abort."""
    retries = []
    monkeypatch.setattr(scheduling._AbortFlag, "_retry", lambda self: retries.append(self.first))
    with scheduling.abort_on_signals():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
        except KeyboardInterrupt:
            pass  # swallowed, as CasADi or a __del__ would
        gc.collect()
        assert retries == [signal.SIGINT]
