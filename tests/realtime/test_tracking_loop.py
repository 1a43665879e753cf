"""Tracking on the real-time loop (issue 11, item 6): the reference in the log, the supervisor's tracking bound.

The loop's logic is tested against the fake clock (deterministic, whatever the load); one test runs a
tracking scenario on the simulated rig in real time, with the attempts of test_runtime.py.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

import sipfbm
from sipfbm.model import kinematics as kin
from sipfbm.tracking import references as R
from sipfbm.scenario import spec as sc
from sipfbm.cli.commands import main
from sipfbm.analysis.readers import read_log, read_run
from sipfbm.realtime.config import RunConfig
from sipfbm.core.columns import LOG_COLUMNS, TRACKING_LOG_COLUMNS, sidecar_path
from sipfbm.realtime.log import LogWriter
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.supervisor import DEFAULT_TRACKING_LIMIT, Limits, Supervisor
from sipfbm.tracking.config import ReferenceSpec

from .fakes import UPRIGHT, FakeClock, FakePlant

PARAMS = sipfbm.Parameters()
SQUARE = (PARAMS.L, PARAMS.L)  # the base at UPRIGHT (q1 = 0, q2 = pi/2), m
ZERO = lambda t, y: np.zeros(2)  # noqa: E731


def run(plant, sup, log=None, duration_s=1.0):
    return run_loop(plant, ZERO, sup, duration_s=duration_s, spin_s=0.0, clock=plant.clock, log=log)


def tracking(reference, **limits):
    return Supervisor(Limits(**limits), params=PARAMS, reference=reference)


def rows(path):
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def ends_safely(plant):
    return plant.kinds()[-2:] == ["disable", "close"] and not np.any(plant.tau) and not plant.enabled


# ------------------------------------------------------------ the log carries the reference
def test_a_tracking_log_has_the_reference_at_each_row(tmp_path):
    circle = R.Circle(SQUARE, 0.03, 1.0, cycles=1, ramp=0.2)
    log = tmp_path / "c.csv"
    result = run(FakePlant(FakeClock()), tracking(circle, tracking_limit=1.0), LogWriter(log, tracking=True))
    assert result.stop_reason == "completed"
    header, data = rows(log)
    assert tuple(header) == TRACKING_LOG_COLUMNS and tuple(header[: len(LOG_COLUMNS)]) == LOG_COLUMNS
    t = data[:, 0]
    assert t[-1] > 0.9 and np.ptp(data[:, -2]) > 0.05  # the reference went round while the base stood still
    np.testing.assert_allclose(data[:, -2:], circle.position(t), atol=1e-7)  # the closed form, not the table


def test_a_log_without_a_reference_keeps_its_columns(tmp_path):
    log = tmp_path / "r.csv"
    run(FakePlant(FakeClock()), Supervisor(Limits(), params=PARAMS), LogWriter(log), duration_s=0.05)
    assert tuple(rows(log)[0]) == LOG_COLUMNS


# ------------------------------------------------------------ the supervisor's tracking bound
def test_a_base_that_leaves_the_reference_trips_when_it_passes_the_bound(tmp_path):
    """The base stands at the square while a 20 mm minimum-jerk step moves away: the distance passes 10 mm
    at the step's midpoint, t = 0.1003 + 0.5 s (S(1/2) = 1/2; between two readings), and the first reading
    after it, at 0.601 s, trips."""
    step = R.Step(SQUARE, (SQUARE[0] + 0.02, SQUARE[1]), duration=1.0, start=0.1003)
    plant, log = FakePlant(FakeClock()), tmp_path / "s.csv"
    result = run(plant, tracking(step, tracking_limit=0.01), LogWriter(log, tracking=True), duration_s=2.0)
    assert "from the reference" in result.stop_reason and "10 mm" in result.stop_reason
    _, data = rows(log)
    t_trip = data[-1, 0]
    assert data[-1, LOG_COLUMNS.index("tripped")] == 1 and np.all(data[:-1, LOG_COLUMNS.index("tripped")] == 0)
    distance = np.hypot(*(step.position(data[:, 0]) - np.array(SQUARE)).T)
    assert distance[-1] > 0.01 >= distance[-2]  # it tripped at the first reading past the bound, not later
    assert t_trip == pytest.approx(0.601, abs=1e-9)
    tracked = result.summary()["tracking"]  # the supervisor's account, against the closed form at the rows
    assert tracked["checked_cycles"] == len(data) and tracked["limit_mm"] == 10.0
    table_mm = 1e3 * 5.78 * 0.02 * 1e-6 / 8  # the 1 ms table's bound |a|max h^2 / 8 (peak 5.77 |b - a| / T^2)
    assert tracked["peak_error_mm"] == pytest.approx(1e3 * distance[-1], abs=table_mm)
    assert tracked["rms_error_mm"] == pytest.approx(1e3 * np.sqrt(np.mean(distance**2)), abs=table_mm)
    assert "tracking" not in run(FakePlant(FakeClock()), Supervisor(params=PARAMS), duration_s=0.01).summary()
    assert ends_safely(plant) and data[-1, LOG_COLUMNS.index("tau1")] == 0.0


def test_a_base_on_its_reference_runs_to_the_end():
    hold = R.Hold((SQUARE[0] + 0.009, SQUARE[1]))  # 9 mm away, under the 10 mm default
    result = run(FakePlant(FakeClock()), tracking(hold), duration_s=0.2)
    assert result.stop_reason == "completed" and Limits().tracking_limit == DEFAULT_TRACKING_LIMIT == 0.01
    far = R.Hold((SQUARE[0] + 0.011, SQUARE[1]))  # a rig that starts away from its reference never gets a torque
    plant = FakePlant(FakeClock())
    result = run_loop(plant, lambda t, y: np.array([0.3, -0.2]), tracking(far), duration_s=0.2, spin_s=0.0,
                      clock=plant.clock)
    assert "from the reference" in result.stop_reason and result.cycles == 0
    assert all(not np.any(c[1]) for c in plant.calls if c[0] == "write") and ends_safely(plant)


def test_the_tilt_limit_still_holds_while_tracking():
    def lean(plant, n, timeout_s):
        if n == 50:
            plant.angles[1] = math.radians(25.0)

    plant = FakePlant(FakeClock(), on_read=lean)
    result = run(plant, tracking(R.Hold(SQUARE)), duration_s=0.2)
    assert result.stop_reason.startswith("tilt 25.00 deg past the limit") and ends_safely(plant)


def test_the_workspace_limit_still_holds_while_tracking():
    def fold(plant, n, timeout_s):
        if n == 30:
            plant.angles[0], plant.angles[3] = math.pi, 0.0  # elbows 4 L apart: no assembly

    plant = FakePlant(FakeClock(), on_read=fold)
    result = run(plant, tracking(R.Hold(SQUARE)), duration_s=0.2)
    assert "out of its workspace" in result.stop_reason and ends_safely(plant)


def test_the_supervisor_reads_the_reference_it_was_given():
    circle = R.Circle(SQUARE, 0.03, 2.0)
    sup = tracking(circle)
    t = np.linspace(-0.5, 5.0, 301)
    np.testing.assert_allclose([sup.reference_at(x) for x in t], circle.position(t), atol=1e-7)
    assert all(math.isnan(v) for v in Supervisor(params=PARAMS).reference_at(1.0))
    with pytest.raises(sipfbm.SettingsError, match="reference"):
        Supervisor(params=PARAMS, reference=[0.1, 0.1])
    for bad in (0.0, -1e-3, math.nan, "1"):
        with pytest.raises(sipfbm.SettingsError, match="tracking_limit"):
            Limits(tracking_limit=bad)


# ------------------------------------------------------------ reading tracking logs back
def test_read_log_takes_the_reference_columns_and_plot_draws_the_tracking_figures(tmp_path):
    config = RunConfig(scenario=sc.load("track-circle"), duration_s=1.0, log_path=str(tmp_path / "c.csv"))
    start = config.scenario.reference.reference.position(0.0)
    q1, q2 = kin.inverse(*start, PARAMS)
    plant = FakePlant(FakeClock(), angles=[q1, 0.0, 0.0, q2])
    result = run(plant, config.supervisor(), config.open_log(), duration_s=1.0)
    assert result.stop_reason == "completed"
    traj = read_run(config.log_path)
    assert traj.reference is not None and traj.meta["reference"]["kind"] == "circle"
    np.testing.assert_allclose(traj.reference, config.scenario.reference.reference.position(traj.t), atol=1e-7)
    np.testing.assert_allclose(traj.z_eq[[0, 3]], kin.inverse(*traj.reference[-1], PARAMS))
    assert main(["plot", config.log_path, "--out", str(tmp_path / "fig")]) == 0
    for key in ("tracking_path", "tracking_error"):
        assert (tmp_path / "fig" / f"{key}.png").stat().st_size > 10_000


def test_an_older_log_without_the_columns_gets_its_reference_rebuilt_from_its_description(tmp_path):
    spec = ReferenceSpec(R.Circle(SQUARE, 0.02, 1.0, cycles=1, ramp=0.25, start=0.1))
    log = tmp_path / "old.csv"
    described = {"params": dataclasses.asdict(PARAMS), "reference": spec.describe()}
    run(FakePlant(FakeClock()), tracking(spec.reference, tracking_limit=1.0), LogWriter(log, described))
    assert tuple(rows(log)[0]) == LOG_COLUMNS
    traj = read_log(log)
    np.testing.assert_allclose(traj.reference, spec.reference.position(traj.t), atol=1e-15)
    assert traj.tracking_summary()["after_s"] == pytest.approx(0.35)  # start + spin-up, from the description


def test_a_description_whose_reference_cannot_be_rebuilt_is_read_without_it(tmp_path):
    log = tmp_path / "odd.csv"
    # the form written before the one form (SI units): not a [reference] table
    old = {"kind": "circle", "start_s": 0.5, "end_s": 12.5, "center": [0.127, 0.127], "radius": 0.03,
           "period": 4.0, "cycles": 2.0, "ramp": 4.0, "phase": 0.0, "start": 0.5}
    run(FakePlant(FakeClock()), Supervisor(params=PARAMS), LogWriter(log, {"params": dataclasses.asdict(PARAMS),
                                                                            "reference": old}), duration_s=0.05)
    traj = read_log(log)
    assert traj.reference is None and "unknown key" in traj.meta["reference_unread"]
    assert traj.meta["reference"] == old


# ------------------------------------------------------------ the run's settings and the command
def test_run_config_hands_the_reference_to_the_supervisor_and_the_log(tmp_path):
    config = RunConfig(scenario=sc.load("track-move"), duration_s=1.0, tracking_limit=0.02,
                       log_path=str(tmp_path / "m.csv"))
    sup = config.supervisor()
    assert sup.limits.tracking_limit == 0.02 and isinstance(sup.reference, R.Tabulated)
    assert sup.reference.reference is config.scenario.reference.reference
    with config.open_log() as writer:
        assert writer.columns == TRACKING_LOG_COLUMNS
    described = json.loads(sidecar_path(config.log_path).read_text())["run"]["reference"]
    assert described == json.loads(json.dumps(config.scenario.reference.describe()))
    plain = RunConfig(scenario=sc.load("paper-experiment"), duration_s=1.0, log_path=str(tmp_path / "p.csv"))
    assert plain.supervisor().reference is None
    with plain.open_log() as writer:
        assert writer.columns == LOG_COLUMNS
    with pytest.raises(sipfbm.SettingsError, match="tracking_limit") as info:
        RunConfig(scenario=sc.load("track-move"), duration_s=1.0, tracking_limit=-1.0)
    assert info.value.settings == ("tracking_limit",)


@pytest.mark.parametrize("reference", [
    'kind = "circle"\ncenter_mm = [127, 127]\nradius_mm = 30\nperiod = 0.6\n',  # too much lean
    'kind = "file"\npath = "ref.csv"\n',  # a file that is not monotonic in t
])
def test_run_refuses_an_infeasible_or_bad_reference_writing_nothing(tmp_path, capsys, reference):
    (tmp_path / "ref.csv").write_text("t,xb,yb\n" + "".join(f"{t % 3},0.127,0.127\n" for t in range(6)))
    scenario = tmp_path / "s.toml"
    scenario.write_text("dt = 0.001\n[reference]\n" + reference)
    log = tmp_path / "never.csv"
    code = main(["run", "--scenario", str(scenario), "--duration", "1", "--log", str(log), "--rt-priority", "0"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("sipfbm: ") and err.count("\n") == 1, err
    assert not log.exists() and not sidecar_path(log).exists()


def test_run_names_a_bad_tracking_limit(tmp_path, capsys):
    code = main(["run", "--scenario", "track-circle", "--duration", "1", "--tracking-limit-mm", "0",
                 "--log", str(tmp_path / "never.csv")])
    err = capsys.readouterr().err
    assert code == 2 and "--tracking-limit-mm" in err and err.count("\n") == 1
    assert not (tmp_path / "never.csv").exists()


# ------------------------------------------------------------ on the simulated rig, in real time
def test_the_simulated_rig_tracks_a_circle_and_logs_the_reference(tmp_path):
    """1.5 turns of a 30 mm, 3 s circle on the simulated rig (paper-experiment encoders, filter, delay).

    Measured (track-circle, 14 s): 0.46 mm RMS, 1.0 mm peak offline; on the loop 1.0 mm RMS, 3.3 mm peak with
    half the deadlines missed on the loaded VM. Bound: 2 mm RMS, and the run completes under the default
    10 mm tracking bound, in one of the attempts."""
    from .test_runtime import PATIENT, in_one_of

    base = sc.load("track-circle")
    spec = dataclasses.replace(base.reference, reference=R.Circle((0.127, 0.127), 0.03, 3.0, cycles=1.5,
                                                                   ramp=1.0, start=0.3))
    scenario = dataclasses.replace(base, reference=spec)

    def attempt(i):
        log = tmp_path / f"c{i}.csv"
        config = RunConfig(scenario=scenario, duration_s=spec.reference.end + 0.2, log_path=str(log),
                           watchdog_s=PATIENT.read_timeout, rt_priority=0)
        result = run_loop(config.make_plant(), config.controller(), config.supervisor(), duration_s=config.duration_s,
                          log=config.open_log(), spin_s=config.spin_s)
        traj = read_log(log)
        np.testing.assert_allclose(traj.reference, spec.reference.position(traj.t), atol=1e-7)
        if result.stop_reason != "completed":
            return [("stop", result.stop_reason)]
        rms = traj.tracking_summary()["rms_error_mm"]
        assert result.tracking["rms_error_mm"] == pytest.approx(rms, rel=1e-6)  # the supervisor's and the log's
        return [] if rms < 2.0 else [("rms mm", rms)]

    in_one_of(attempt)
