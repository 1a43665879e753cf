"""Figures of a run (Figs. 6-11 of the paper and the base path), on synthetic trajectories."""

import math

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from sipfbm import Parameters
from sipfbm.analysis import plots
from sipfbm.core import state as S
from sipfbm.sim.trajectory import Trajectory

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def synthetic(duration=5.0, dt=1e-3, **kwargs):
    """Damped oscillations about the paper's equilibrium, small torques, base near (L, L)."""
    t = np.arange(0.0, duration + dt / 2, dt)
    n = len(t)
    decay = np.exp(-1.2 * t)
    errors = np.column_stack([
        math.radians(3.0) * decay * np.cos(4.0 * t),   # q1~
        math.radians(5.0) * decay * np.cos(6.0 * t),   # phi~
        math.radians(-2.0) * decay * np.sin(6.0 * t),  # theta~
        math.radians(-4.0) * decay * np.sin(4.0 * t),  # q2~
    ])
    z = np.zeros((n, S.N_STATE))
    z[:, S.POS] = S.PAPER_EQUILIBRIUM[S.POS] - errors
    tau = 0.05 * np.column_stack([decay * np.sin(5.0 * t), -decay * np.cos(5.0 * t)])
    base = np.column_stack([0.127 + 0.004 * decay * np.sin(3.0 * t),
                            0.127 + 0.003 * decay * np.cos(3.0 * t)])
    return Trajectory(t=t, z=z, beta=np.zeros((n, 2)), tau=tau, base=base,
                      energy=np.full(n, 0.19), closure=np.zeros(n), **kwargs)


@pytest.fixture
def traj():
    return synthetic()


@pytest.fixture
def fell():
    return synthetic(duration=2.0, status="fell", message="tilt above 30 deg", t_event=1.75)


@pytest.fixture
def knocked():
    return synthetic(duration=15.0, meta={"knocks": [{"t": 6.0, "duration": 0.2},
                                                     {"t": 8.0, "duration": 0.3, "tau": 0.1}]})


def labels(ax):
    return ax.get_legend_handles_labels()[1]


def knock_patches(ax):
    return [p for p in ax.patches if p.get_label() in ("knock", "_nolegend_")]


def vlines(ax):
    """Lines drawn at a constant x (axvline)."""
    return [ln for ln in ax.get_lines() if np.ptp(np.asarray(ln.get_xdata(), float)) == 0]


@pytest.mark.parametrize("func, expected", [
    (plots.plot_joint_errors, [r"$\tilde{q}_1$", r"$\tilde{q}_2$"]),
    (plots.plot_pendulum_errors, [r"$\tilde{\phi}$", r"$\tilde{\theta}$"]),
    (plots.plot_torques, [r"$\tau_1$", r"$\tau_2$"]),
])
def test_time_plots_return_axes_with_two_labelled_lines(traj, func, expected):
    ax = func(traj)
    assert isinstance(ax, Axes)
    assert len(ax.get_lines()) == 2
    assert labels(ax) == expected
    assert "(s)" in ax.get_xlabel()
    assert ax.get_legend() is not None
    assert not knock_patches(ax) and not vlines(ax)


def test_time_plots_draw_on_the_given_axes(traj):
    fig = Figure()
    ax = fig.add_subplot()
    assert plots.plot_joint_errors(traj, ax=ax) is ax
    assert plots.plot_base_path(traj, ax) is ax


def test_joint_error_plot_shows_degrees_of_the_paper_errors(traj):
    ax = plots.plot_joint_errors(traj)
    q1_line, q2_line = ax.get_lines()
    np.testing.assert_array_equal(q1_line.get_xdata(), traj.t)
    np.testing.assert_allclose(q1_line.get_ydata(), np.degrees(traj.errors[:, S.Q1]))
    np.testing.assert_allclose(q2_line.get_ydata(), np.degrees(traj.errors[:, S.Q2]))
    # desired minus actual: at t = 0, q1~ = +3 deg and q1 = -3 deg
    assert q1_line.get_ydata()[0] == pytest.approx(3.0)
    assert "deg" in ax.get_ylabel()


def test_pendulum_error_plot_shows_degrees_of_phi_and_theta(traj):
    phi_line, theta_line = plots.plot_pendulum_errors(traj).get_lines()
    np.testing.assert_allclose(phi_line.get_ydata(), np.degrees(traj.errors[:, S.PHI]))
    np.testing.assert_allclose(theta_line.get_ydata(), np.degrees(traj.errors[:, S.THETA]))


def test_torques_are_held_steps_in_newton_metres(traj):
    ax = plots.plot_torques(traj)
    for line, column in zip(ax.get_lines(), traj.tau.T):
        assert line.get_drawstyle() == "steps-post"
        np.testing.assert_array_equal(line.get_ydata(), column)
    assert "N m" in ax.get_ylabel()


def test_base_path_in_mm_with_start_end_and_set_point(traj):
    ax = plots.plot_base_path(traj)
    assert isinstance(ax, Axes)
    assert labels(ax) == ["base path", "start", "end", "set point"]
    path, start, end, target = ax.get_lines()
    np.testing.assert_allclose(path.get_xdata(), 1e3 * traj.base[:, 0])
    np.testing.assert_allclose(path.get_ydata(), 1e3 * traj.base[:, 1])
    np.testing.assert_allclose([start.get_xdata()[0], start.get_ydata()[0]], 1e3 * traj.base[0])
    np.testing.assert_allclose([end.get_xdata()[0], end.get_ydata()[0]], 1e3 * traj.base[-1])
    np.testing.assert_allclose([target.get_xdata()[0], target.get_ydata()[0]], [127.0, 127.0])
    assert ax.get_aspect() == 1.0
    assert "mm" in ax.get_xlabel() and "mm" in ax.get_ylabel()


def test_base_path_set_point_follows_params(traj):
    ax = plots.plot_base_path(traj, params=Parameters(L=0.2))
    target = ax.get_lines()[-1]
    np.testing.assert_allclose([target.get_xdata()[0], target.get_ydata()[0]], [200.0, 200.0])


def test_unreachable_set_point_is_left_out(traj):
    traj.z_eq = S.upright_state(math.pi, 0.0)  # elbows 4 L apart: the loop cannot close
    assert plots.set_point_base(traj) is None
    assert "set point" not in labels(plots.plot_base_path(traj))


@pytest.mark.parametrize("func", [plots.plot_joint_errors, plots.plot_pendulum_errors,
                                  plots.plot_torques])
def test_event_is_marked_on_time_plots(fell, func):
    ax = func(fell)
    (line,) = vlines(ax)
    assert line.get_xdata()[0] == pytest.approx(1.75)
    assert any(lab.startswith("fell") and "1.75" in lab for lab in labels(ax))
    assert len(ax.get_lines()) == 3


def test_end_of_a_fallen_run_is_labelled(fell):
    assert "end (fell)" in labels(plots.plot_base_path(fell))


@pytest.mark.parametrize("func", [plots.plot_joint_errors, plots.plot_pendulum_errors,
                                  plots.plot_torques])
def test_knocks_are_shaded_with_one_legend_entry(knocked, func):
    ax = func(knocked)
    spans = knock_patches(ax)
    assert len(spans) == 2
    extents = sorted((p.get_x(), p.get_x() + p.get_width()) for p in spans)
    np.testing.assert_allclose(extents, [(6.0, 6.2), (8.0, 8.3)])
    assert labels(ax).count("knock") == 1


def test_malformed_knocks_are_rejected(traj):
    traj.meta["knocks"] = [{"t": 6.0}]
    with pytest.raises(ValueError, match="duration"):
        plots.plot_joint_errors(traj)


def test_figures_have_the_four_keys_and_titles(traj):
    figs = plots.figures(traj, title="paper-simulation")
    assert list(figs) == ["joint_errors", "pendulum_errors", "torques", "base_path"]
    assert all(isinstance(f, Figure) for f in figs.values())
    titles = {k: f.get_suptitle() for k, f in figs.items()}
    assert titles["joint_errors"] == "paper-simulation: position errors of q1, q2 (cf. Fig. 6/8)"
    assert "Fig. 7/9" in titles["pendulum_errors"]
    assert "Figs. 10/11" in titles["torques"]
    assert titles["base_path"].startswith("paper-simulation: ")
    assert plots.figures(traj)["torques"].get_suptitle().startswith("Applied torques")


def test_save_writes_four_pngs(tmp_path, knocked):
    outdir = tmp_path / "a" / "b"
    paths = plots.save(plots.figures(knocked, title="experiment"), outdir)
    assert paths == [outdir / f"{k}.png" for k in plots.FIGURE_KEYS]
    for path in paths:
        data = path.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 1000


def test_save_lets_os_errors_through(tmp_path, traj):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(OSError):
        plots.save(plots.figures(traj), blocker / "out")


def test_trajectory_plot_uses_this_module(tmp_path, traj):
    assert set(traj.plot()) == set(plots.FIGURE_KEYS)
    assert len(traj.plot(tmp_path, title="x")) == 4
