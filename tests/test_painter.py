"""The figure painter: the same PNG bytes from its child as drawn here, and no child left behind."""

import os
import signal

import numpy as np
import pytest

import sipfbm
from sipfbm.analysis.painter import Painter, png_figures
from sipfbm.analysis.plots import figure_keys

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="the painter's child needs os.fork (POSIX)")


@pytest.fixture(scope="module")
def run():
    model = sipfbm.SIPFBM(sipfbm.Parameters())
    z0 = np.array(sipfbm.PAPER_EQUILIBRIUM, dtype=float)
    z0[1] += np.radians(2.0)
    return sipfbm.simulate(model, sipfbm.LQRController(sipfbm.PAPER_K), z0, 0.3, 1e-3)


@pytest.fixture(scope="module")
def drawn_here(run):
    return png_figures(run, "t")


def test_png_figures_are_png_files_of_every_figure(run, drawn_here):
    assert tuple(drawn_here) == figure_keys(run)
    assert all(png.startswith(b"\x89PNG\r\n\x1a\n") for png in drawn_here.values())


def test_the_child_draws_the_same_bytes_as_this_process(run, drawn_here):
    with Painter() as painter:
        assert painter.forked
        assert painter.draw(run, "t") == drawn_here
        assert painter.answered  # from the child, not drawn here after all


def test_a_tracking_run_is_split_between_child_and_grandchild(run):
    tracking = sipfbm.Trajectory(t=run.t, z=run.z, tau=run.tau, z_eq=run.z_eq, beta=run.beta, base=run.base,
                                 energy=run.energy, closure=run.closure, reference=run.base + 1e-3)
    keys = figure_keys(tracking)
    assert len(keys) == 6
    with Painter() as painter:
        assert painter.draw(tracking) == png_figures(tracking)
        assert painter.answered


def test_a_child_that_died_is_replaced_by_drawing_here(run, drawn_here):
    painter = Painter()
    os.kill(painter._child.pid, signal.SIGKILL)
    painter._child.join()
    assert painter.draw(run, "t") == drawn_here
    assert not painter.answered and not painter.forked


def test_a_run_that_cannot_be_sent_is_drawn_here(run, drawn_here):
    unpicklable = sipfbm.Trajectory(t=run.t, z=run.z, tau=run.tau, z_eq=run.z_eq, beta=run.beta, base=run.base,
                                    energy=run.energy, closure=run.closure)
    unpicklable.meta["hook"] = lambda: None  # a lambda does not pickle
    with Painter() as painter:
        assert painter.draw(unpicklable, "t") == drawn_here
        assert not painter.answered


def test_the_child_ends_with_the_painter_with_or_without_a_run():
    painter = Painter()
    child = painter._child
    painter.close()
    assert not child.is_alive() and child.exitcode == 0
    painter.close()  # idempotent


def test_a_disabled_painter_starts_nothing_and_still_draws(run, drawn_here):
    painter = Painter(enabled=False)
    assert not painter.forked
    assert painter.draw(run, "t") == drawn_here
