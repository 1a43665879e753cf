"""Tracking runs (issue 11): scenarios with a [reference], `sipfbm track`, `workspace`, `gains --schedule`."""

import csv
import dataclasses
import json
import math

import numpy as np
import pytest

import sipfbm
from sipfbm import Sensors
from sipfbm.scenario import spec as sc
from sipfbm.cli.commands import main
from sipfbm.core.columns import TRACKING_CSV_COLUMNS
from sipfbm.sim.trajectory import Trajectory


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def circle():
    return sc.load("track-circle")


def test_circle_converges_at_sampled_zoh_with_the_schedule(circle):
    s = dataclasses.replace(circle, sensors=Sensors(), delay=0)
    traj = sc.run(s)
    tr = traj.summary()["tracking"]
    assert traj.status == "completed" and traj.meta["tracking"]["gains"] == "schedule"
    assert tr["rms_error_after_mm"] < 0.05 and tr["peak_error_after_mm"] < 0.1
    assert math.degrees(traj.tilt.max()) < 1.0


def test_circle_under_the_paper_experiment_sensor_model(circle):
    traj = sc.run(circle)  # 4096-count encoders, 20 Hz filtered velocities, one-sample delay
    err = np.hypot(*traj.tracking_error.T)
    late = traj.t > 4.5
    assert traj.status == "completed"
    assert err[late].max() < 2.5e-3 and np.sqrt(np.mean(err[late] ** 2)) < 1e-3  # bounded after the transient
    # and it does not grow: the last turn is no worse than the first after the spin-up
    first, last = (traj.t > 4.5) & (traj.t < 6.5), (traj.t > 6.5) & (traj.t < 8.5)
    assert err[last].max() < 1.5 * err[first].max() + 2e-4
    assert math.degrees(traj.tilt.max()) < 5.0


def test_the_baseline_is_far_worse(circle):
    spec = dataclasses.replace(circle.reference, feedforward=False, schedule=False)
    base = sc.run(dataclasses.replace(circle, reference=spec, gains="paper", sensors=Sensors(), delay=0))
    best = sc.run(dataclasses.replace(circle, sensors=Sensors(), delay=0))
    assert base.summary()["tracking"]["rms_error_mm"] > 10 * best.summary()["tracking"]["rms_error_mm"]


def test_shipped_tracking_scenarios_load():
    for name in ("track-circle", "track-figure-eight", "track-move"):
        s = sc.load(name)
        assert s.reference is not None and s.t_final >= s.reference.reference.end
        x, y = s.reference.reference.position(0.0)
        assert sipfbm.model.kinematics.direct(s.z0[0], s.z0[3]) == pytest.approx((x, y), abs=1e-12)


def test_simulate_writes_the_reference_beside_the_state(capsys, tmp_path):
    scen = tmp_path / "mine.toml"
    scen.write_text('dt = 0.002\ngains = "lqr"\n[reference]\nkind = "step"\nfrom_mm = [100, 100]\n'
                    'to_mm = [150, 120]\nduration = 1.5\nstart = 0.5\n')
    code, out, err = run(capsys, "simulate", str(scen), "--out", str(tmp_path / "out"), "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["tracking"]["rms_error_mm"] < 0.1 and summary["status"] == "completed"
    with open(tmp_path / "out" / "trajectory.csv") as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == TRACKING_CSV_COLUMNS
    back = Trajectory.from_csv(tmp_path / "out" / "trajectory.csv")
    np.testing.assert_allclose(back.reference[-1], (0.15, 0.12), atol=1e-12)
    for key in ("tracking_path", "tracking_error"):
        assert (tmp_path / "out" / f"{key}.png").stat().st_size > 10_000


def test_track_command(capsys, tmp_path):
    out = tmp_path / "c"
    code, text, err = run(capsys, "track", "circle", "--cycles", "1", "--ramp", "2", "--sensors", "paper-experiment",
                          "--out", str(out))
    assert code == 0, err
    assert "tracking error    RMS" in text and (out / "tracking_path.png").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tracking"]["peak_error_after_mm"] < 2.5 and summary["reference"]["kind"] == "circle"


@pytest.mark.parametrize("args, words", [
    (["circle", "--radius-mm", "150"], "out of reach"),
    (["circle", "--period", "0.5"], "lean"),
    (["line", "--from-mm", "127", "100", "--to-mm", "127", "219", "--duration", "3"], "serial singularity"),
    (["step", "--to-mm", "200", "100"], "missing key 'from_mm'"),
    (["figure-eight", "--amplitude-mm", "90", "-5"], "amplitude"),
])
def test_track_refuses_bad_references_writing_nothing(capsys, tmp_path, args, words):
    out = tmp_path / "never"
    code, _, err = run(capsys, "track", *args, "--out", str(out))
    assert code == 2 and words in err and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize("text", [
    "x,y\n1,2\n", "t,xb,yb\n0,0.1,0.1\n", "t,xb,yb\n" + "".join(f"{t % 3},0.1,0.1\n" for t in range(6)),
    "t,xb,yb\n" + "".join(f"{t},0.1,inf\n" for t in range(6)),
    "t,xb,yb\n" + "".join(f"{t},0.1,nan\n" for t in range(6)),
    "t,xb,yb\n" + "".join(f"{t},0.1,0.1x\n" for t in range(6)),  # malformed: not numbers
    "t,xb,yb\n" + "".join(f"{t},0.1\n" for t in range(6)),  # malformed: two values
    "t,xb,yb\n\x00\x01,\"\n",  # malformed: not CSV of numbers at all
    "t,xb,yb\n" + "".join(f"{t},{0.1 + 0.1 * t},0.1\n" for t in range(6)),  # out of reach
])
def test_track_refuses_bad_reference_files(capsys, tmp_path, text):
    path = tmp_path / "ref.csv"
    path.write_text(text)
    out = tmp_path / "never"
    code, _, err = run(capsys, "track", "file", "--path", str(path), "--out", str(out))
    assert code == 2 and err.startswith("sipfbm: ") and err.count("\n") == 1, err
    assert not out.exists()


def test_a_reference_file_is_tracked(capsys, tmp_path):
    path = tmp_path / "ref.csv"
    t = np.linspace(0, 3, 13)
    path.write_text("t,xb,yb\n" + "".join(f"{a},{0.1 + 0.01 * a},{0.12 + 0.005 * np.sin(a)}\n" for a in t))
    code, _, err = run(capsys, "track", "file", "--path", str(path), "--out", str(tmp_path / "o"), "--no-figures")
    assert code == 0, err


def test_scenario_reference_errors_name_the_key(tmp_path):
    for body, words in [('[reference]\nkind = "spiral"\n', "kind"),
                        ('[reference]\nkind = "circle"\ncenter_mm = [127, 127]\nradius_mm = 30\n', "period"),
                        ('[reference]\nkind = "circle"\ncenter_mm = [127]\nradius_mm = 30\nperiod = 4\n', "center_mm"),
                        ('[reference]\nkind = "hold"\nradius_mm = 3\n', "unknown key 'radius_mm'"),
                        ('[reference]\nkind = "hold"\nat_mm = [127, 127]\nfeedforward = 1\n', "feedforward")]:
        path = tmp_path / "s.toml"
        path.write_text("dt = 0.001\n" + body)
        with pytest.raises(sc.ScenarioError, match=words):
            sc.load(path)


def test_gains_schedule_and_workspace_commands(capsys, tmp_path):
    out = tmp_path / "s.npz"
    code, text, err = run(capsys, "gains", "--schedule", "--grid", "9", "-o", str(out))
    assert code == 0 and out.exists() and "designs" in text, err
    code, _, err = run(capsys, "gains", "--schedule")
    assert code == 2 and "-o" in err
    rig = tmp_path / "rig.toml"
    rig.write_text("mp = 0.2\n")
    code, _, err = run(capsys, "workspace", "-o", str(tmp_path / "w"), "--schedule-file", str(out),
                       "--params", str(rig))
    assert code == 2 and "another rig" in err and not (tmp_path / "w" / "workspace.png").exists()
    code, text, err = run(capsys, "workspace", "-o", str(tmp_path / "w"), "--resolution", "15",
                          "--schedule-file", str(out), "--json")
    assert code == 0, err
    summary = json.loads(text)
    assert 0 < summary["paper_K_stable_fraction"] < 1 and summary["schedule_stable_fraction_of_covered"] == 1.0
    assert (tmp_path / "w" / "workspace.png").stat().st_size > 20_000


# ------------------------------------------------------------ one serialised form of a reference
def _specs(tmp_path):
    from sipfbm.tracking import references as R
    from sipfbm.tracking.config import spec_from_table

    path = tmp_path / "path.csv"
    t = np.linspace(0, 3, 13)
    path.write_text("t,xb,yb\n" + "".join(f"{a},{0.1 + 0.01 * a},{0.12 + 0.005 * np.sin(a)}\n" for a in t))
    tables = [{"kind": "hold", "at_mm": [120, 110]},
              {"kind": "step", "from_mm": [60, 70], "to_mm": [200, 110], "duration": 2.5, "start": 0.25},
              {"kind": "line", "from_mm": [60, 70], "to_mm": [200, 110], "duration": 3.0},
              {"kind": "circle", "center_mm": [127, 127], "radius_mm": 25, "period": 3.5, "phase_deg": 40,
               "cycles": 1.25, "margin": 0.25, "grid": 9, "lean_limit_deg": 8, "feedforward": False},
              {"kind": "figure-eight", "center_mm": [127, 100], "amplitude_mm": [80, 40], "period": 6.0,
               "schedule": False},
              {"kind": "file", "path": "path.csv"}]
    return [spec_from_table(tb, "test", start_base=(0.1, 0.11), base_dir=tmp_path) for tb in tables], R


def test_a_reference_is_written_in_its_scenario_table_form_and_rebuilt_from_it(tmp_path):
    """describe() is the [reference] table (every default resolved) plus start_s, end_s; rebuilding it
    gives the same path, the same options, and a TOML scenario made of it loads to the same run."""
    from sipfbm.tracking.config import DERIVED_KEYS, spec_from_description, spec_from_table, to_table

    specs, R = _specs(tmp_path)
    for spec in specs:
        described = json.loads(json.dumps(spec.describe()))
        assert described["start_s"] == spec.reference.start and described["end_s"] == spec.reference.end
        back = spec_from_description(described, "log")
        again = spec_from_table(to_table(spec), "table", start_base=(0.0, 0.0))  # no default left to the start
        t = np.linspace(spec.reference.start - 1, spec.reference.end + 1, 1501)
        for other in (back, again):
            np.testing.assert_allclose(other.reference.position(t), spec.reference.position(t), atol=1e-15, rtol=0)
            assert (other.feedforward, other.schedule, other.grid, other.margin) == \
                (spec.feedforward, spec.schedule, spec.grid, spec.margin)
            assert other.lean_limit == pytest.approx(spec.lean_limit, rel=1e-15)
        toml = tmp_path / f"{spec.reference.kind}.toml"
        table = {k: v for k, v in described.items() if k not in DERIVED_KEYS}
        toml.write_text("dt = 0.001\n[reference]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in table.items()))
        loaded = sc.load(toml).reference
        np.testing.assert_allclose(loaded.reference.position(t), spec.reference.position(t), atol=1e-15, rtol=0)


def test_the_run_description_and_the_summary_record_the_same_form():
    from sipfbm.realtime.config import RunConfig

    scen = sc.load("track-circle")
    run_form = RunConfig(scenario=scen, duration_s=1.0).description()["reference"]
    short = dataclasses.replace(scen, t_final=0.05)
    assert sc.run(short).meta["reference"] == run_form == scen.reference.describe()
    assert run_form["center_mm"] == [127.0, 127.0] and run_form["radius_mm"] == 30.0


def test_a_description_that_disagrees_with_itself_is_refused():
    from sipfbm.tracking.config import spec_from_description

    described = sc.load("track-circle").reference.describe()
    with pytest.raises(sipfbm.SettingsError, match="end_s"):
        spec_from_description(dict(described, end_s=99.0), "log")
    with pytest.raises(sipfbm.SettingsError, match="unknown key 'radius'"):
        spec_from_description(dict(described, radius=0.03), "log")
    with pytest.raises(sipfbm.SettingsError, match="must be a table"):
        spec_from_description([1, 2], "log")


@pytest.mark.parametrize("reference", [
    'kind = "circle"\ncenter_mm = [127, 127]\nradius_mm = 30\nperiod = 0.6\n',  # too much lean mid-path
    'kind = "line"\nfrom_mm = [127, 100]\nto_mm = [127, 219]\nduration = 3\n',  # a singularity on the way
    'kind = "file"\npath = "ref.csv"\n',  # a file that is not monotonic in t
])
def test_simulate_refuses_an_infeasible_reference_writing_nothing(capsys, tmp_path, reference):
    (tmp_path / "ref.csv").write_text("t,xb,yb\n" + "".join(f"{t % 3},0.127,0.127\n" for t in range(6)))
    scen = tmp_path / "s.toml"
    scen.write_text("dt = 0.001\n[reference]\n" + reference)
    out = tmp_path / "never"
    code, _, err = run(capsys, "simulate", str(scen), "--out", str(out))
    assert code == 2 and err.startswith("sipfbm: ") and err.count("\n") == 1, err
    assert not out.exists()


def test_across_the_workspace_the_papers_k_fails_even_with_feedforward_and_the_schedule_holds():
    """The figure-eight (180 x 100 mm) leaves the region where the paper's K stabilizes (sipfbm workspace): with
    the same feedforward, the paper's fixed K loses the pendulum there (out of the workspace at about 4.5 s,
    benchmarks/bench_tracking.py), the schedule tracks it."""
    eight = dataclasses.replace(sc.load("track-figure-eight"), sensors=Sensors(), delay=0, t_final=8.0)
    fixed = dataclasses.replace(eight, gains="paper", reference=dataclasses.replace(eight.reference, schedule=False))
    lost, held = sc.run(fixed), sc.run(eight)
    assert lost.status != "completed" and lost.t[-1] < 6.0
    assert held.status == "completed" and held.summary()["tracking"]["peak_error_mm"] < 0.05
