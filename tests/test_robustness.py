"""Bad input everywhere lands softly: each case here is a row of docs/robustness.md.

Library errors are sipfbm's own types with the offending value in the message;
the CLI prints one line on stderr and exits 2; nothing hangs or returns NaN.
"""

import math
import re
import string

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import sipfbm
from sipfbm import ParameterError, SettingsError, SingularityError, StateError, UnreachableError
from sipfbm.model import kinematics as kin
from sipfbm.scenario import spec as sc
from sipfbm.cli.commands import main
from sipfbm.core.errors import SipfbmError
from sipfbm.core.params import PARAM_NAMES

MODEL = sipfbm.SIPFBM()
Z0 = np.array([0, math.radians(5), -math.radians(5), math.pi / 2, 0, 0, 0, 0])
PAPER = sipfbm.LQRController(sipfbm.PAPER_K)


def cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err):
    assert code == 2
    assert err.startswith("sipfbm: ") and err.count("\n") == 1 and "Traceback" not in err


# ------------------------------------------------------------------ API rows
@pytest.mark.parametrize(
    "call, error, words",
    [
        (lambda: kin.direct(-0.5, 0.5), UnreachableError, "q1"),  # elbows 2.2 L apart
        (lambda: kin.inverse(1.0, 1.0), UnreachableError, "1.0"),
        (lambda: kin.direct(math.pi, math.pi), SingularityError, "q1"),
        (lambda: kin.passive_jacobian(math.pi, math.pi), SingularityError, ""),
        (lambda: kin.direct(math.nan, 1.0), SipfbmError, "q1"),
        (lambda: MODEL.forward_dynamics(np.zeros(7), np.zeros(2)), StateError, "shape"),
        (lambda: MODEL.forward_dynamics(np.zeros((3, 8, 1)), np.zeros(2)), StateError, "shape"),
        (lambda: MODEL.forward_dynamics(["a"] * 8, np.zeros(2)), StateError, "numeric"),
        (lambda: MODEL.forward_dynamics(np.r_[Z0[:7], np.inf], np.zeros(2)), StateError, "non-finite"),
        (lambda: MODEL.forward_dynamics(Z0, [np.nan, 0]), StateError, "non-finite input"),
        (lambda: MODEL.energy(np.r_[math.pi, Z0[1:]]), UnreachableError, "q1"),
        (lambda: MODEL.linearize(Z0), StateError, "upright"),
        (lambda: sipfbm.Parameters(mp=-1.0), ParameterError, "mp"),
        (lambda: sipfbm.Parameters(L=1e30), ParameterError, "implausibly large"),
        (lambda: sipfbm.Parameters(m1=10**400), ParameterError, "too large"),
        (lambda: sipfbm.Parameters(lc2=0.5), ParameterError, "outside its link"),
        (lambda: sipfbm.Parameters.from_dict({"mass": 1.0}), ParameterError, "mass"),
        (lambda: sipfbm.simulate(MODEL, sipfbm.PAPER_K, Z0, 1.0), SettingsError, "callable"),
        (lambda: sipfbm.simulate(MODEL, sipfbm.LQRController(sipfbm.PAPER_K), Z0, 1e9, 1e-3), SettingsError,
         "samples"),
        (lambda: sipfbm.simulate(MODEL, sipfbm.LQRController(sipfbm.PAPER_K), Z0, 1.0, 1e-3, substeps=10**9),
         SettingsError, "substeps"),
        (lambda: sipfbm.simulate(MODEL, sipfbm.LQRController(sipfbm.PAPER_K), np.r_[math.pi, Z0[1:]], 1.0),
         UnreachableError, "q1"),
        (lambda: sipfbm.LQRController(np.ones((2, 7))), SettingsError, "K"),
        (lambda: sipfbm.LQRController(sipfbm.PAPER_K, tau_limit=-1), SettingsError, "tau_limit"),
        (lambda: sipfbm.Sensors(counts_per_rev=(0, 1, 1, 1)), SettingsError, "counts_per_rev"),
        (lambda: sipfbm.Sensors(counts_per_rev=(1e-300, 1, 1, 1)), SettingsError, "at least 1"),  # was accepted
        (lambda: sipfbm.Knock(1.0, 0.0, (1, 0)), SettingsError, "duration"),
        (lambda: sipfbm.Knock(1.0, 0.01, (1, 0, 0)), SettingsError, "(Fx, Fy)"),
        (lambda: sipfbm.simulate(MODEL, PAPER, Z0, 1.0, 1e-3, knocks=[sipfbm.Knock(0.1, 0.01, (1, 0), arm=0.2),
                                                                    sipfbm.Knock(0.5, 0.01, (1, 0), arm=0.3)]),
         SettingsError, "same point"),
        (lambda: sipfbm.simulate(MODEL, PAPER, Z0, 1.0, None, output_dt=0.0), SettingsError, "output_dt"),
        (lambda: sipfbm.simulate(MODEL, PAPER, Z0, 1.0, None, sensors=sipfbm.Sensors(velocity="filtered")),
         SettingsError, "continuous control"),
        (lambda: sipfbm.simulate(MODEL, PAPER, Z0, 1.0, None, delay=1), SettingsError, "continuous control"),
        (lambda: sc.load("no-such-scenario"), sc.ScenarioError, "no-such-scenario"),
    ],
)
def test_api_bad_input_raises_sipfbm_errors(call, error, words):
    with pytest.raises(error) as info:
        call()
    assert isinstance(info.value, SipfbmError)
    assert words in str(info.value)


def test_a_controller_returning_nan_is_named():
    class NaNController:
        def __call__(self, t, y):
            return [math.nan, 0.0]

    with pytest.raises(StateError, match="non-finite torque"):
        sipfbm.simulate(MODEL, NaNController(), Z0, 0.1, 1e-3)
    with pytest.raises(StateError, match="non-finite torque"):
        sipfbm.simulate(MODEL, NaNController(), Z0, 0.1, None)


def test_a_controller_returning_the_wrong_shape_is_named():
    with pytest.raises(StateError, match="shape"):
        sipfbm.simulate(MODEL, lambda t, y: [0.0, 0.0, 0.0], Z0, 0.1, 1e-3)


@pytest.mark.parametrize("dt, method", [(1e-3, "fast"), (1e-3, "reference"), (None, "fast")])
def test_a_simulation_that_blows_up_stops_with_a_status_and_keeps_its_data(dt, method):
    """Gains a million times too high: the run ends with a status, no exception, no NaN, no hang."""
    crazy = sipfbm.LQRController(1e6 * sipfbm.PAPER_K)
    traj = sipfbm.simulate(MODEL, crazy, Z0, 1.0, dt, method=method)
    assert traj.status in {"unreachable", "singular", "non-finite", "stiff", "fell"}
    assert traj.message and len(traj.t) >= 1
    assert np.all(np.isfinite(traj.z))


# ------------------------------------------------------------------ CLI rows
@pytest.mark.parametrize(
    "args, words",
    [
        (["kinematics", "direct", "-0.5", "0.5"], "q1"),
        (["kinematics", "inverse", "1", "1"], "out of reach"),
        (["kinematics", "direct", "3.141592653589793", "3.141592653589793"], "collinear"),
        (["kinematics", "direct", "inf", "1"], "q1"),
        (["kinematics", "direct", "1e400", "1"], "q1"),
        (["kinematics", "direct", "x", "1"], "Q1"),
        (["kinematics", "direct", "0"], "Missing argument"),
        (["simulate", "no-such-scenario"], "unknown scenario"),
        (["simulate", "--t-final", "-1"], "t_final"),
        (["simulate", "--t-final", "nan"], "t_final"),
        (["simulate", "--gains", "pid"], "gains"),
        (["gains", "--dt", "0"], "--dt"),
        (["gains", "--dt", "1e300"], "e^(A dt) overflows"),  # was a traceback (NaN in expm)
        (["gains", "--dt", "1e-300"], "Riccati equation has no stabilizing solution"),  # was a traceback
        (["sweep", "--runs", "0"], "runs"),
        (["sweep", "--dt", "2", "--t-final", "1"], "--dt"),
        (["sweep", "--t-final", "1e300"], "at most 1e+07"),  # was a traceback (array too large)
        (["sweep", "--dt", "1e-9"], "at most 1e+07"),  # would have allocated 2 x 14 GB
        (["simulate", "--t-final", "1e300"], "at most 1e+07"),
        (["bogus"], "No such command"),
    ],
)
def test_cli_bad_input_is_one_line_with_status_2(capsys, tmp_path, args, words):
    if args[0] == "simulate":
        args = args + ["--out", str(tmp_path / "out"), "--no-figures"]
    code, _, err = cli(capsys, *args)
    assert_one_line_error(code, err)
    assert words in err


@pytest.mark.parametrize(
    "text, words",
    [
        ("mp = \n", "not valid TOML"),
        ("mp = 'heavy'\n", "mp"),
        ("mp = 1e999\n", "mp"),
        ("mp = 1e300\n", "mp"),
        ("mp = 123456789012345678901234567890\n", "mp"),
        ("[parameters]\n[parameters.deep]\nx = 1\n", "deep"),
        ("pendulum_mass = 1\n", "pendulum_mass"),
        ("L = [1, 2]\n", "L"),
        ("\x00\x01binary", "TOML"),
    ],
)
def test_hostile_parameter_files(capsys, tmp_path, text, words):
    path = tmp_path / "rig.toml"
    path.write_text(text)
    code, _, err = cli(capsys, "gains", "--params", path)
    assert_one_line_error(code, err)
    assert words in err


def test_unwritable_output_directory_and_missing_files(capsys, tmp_path):
    (tmp_path / "f").write_text("")
    code, _, err = cli(capsys, "simulate", "--out", tmp_path / "f" / "sub")
    assert_one_line_error(code, err)
    code, _, err = cli(capsys, "simulate", tmp_path / "missing.toml", "--out", tmp_path / "o")
    assert_one_line_error(code, err)
    code, _, err = cli(capsys, "gains", "--params", tmp_path)
    assert_one_line_error(code, err)


def test_a_failed_run_keeps_what_the_user_already_had(capsys, tmp_path):
    """A bad scenario errors out before anything in the output directory is touched."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "trajectory.csv").write_text("precious\n")
    bad = tmp_path / "bad.toml"
    bad.write_text("z0_deg = [180, 0, 0, 0, 0, 0, 0, 0]\ndt = 0.001\n")
    code, _, err = cli(capsys, "simulate", bad, "--out", out)
    assert_one_line_error(code, err)
    assert (out / "trajectory.csv").read_text() == "precious\n"


# ------------------------------------------------------- property-based rows
finite_or_not = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30),
                          st.text(max_size=5), st.booleans(), st.none(), st.lists(st.floats(), max_size=3))


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(list(PARAM_NAMES) + ["bogus", "M", "l"]), finite_or_not, max_size=6))
def test_parameter_loader_accepts_or_names_the_problem(data):
    try:
        p = sipfbm.Parameters.from_dict(data)
    except ParameterError as exc:
        assert any(str(k) in str(exc) for k in data)
    else:
        assert all(math.isfinite(v) for v in p.as_array())


scenario_values = st.one_of(finite_or_not, st.dictionaries(st.text(max_size=4), st.floats(), max_size=2),
                            st.lists(st.floats(-1e3, 1e3), min_size=8, max_size=8))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(sorted(sc._TOP_KEYS) + ["extra"]), scenario_values, max_size=6))
def test_scenario_loader_accepts_or_names_the_key(data):
    try:
        s = sc.from_dict(data, "fuzz")
    except sc.ScenarioError as exc:
        assert "fuzz" in str(exc)
    else:
        assert s.z0.shape == (8,) and np.all(np.isfinite(s.z0))


cli_number = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                       st.text(alphabet=string.printable, max_size=8).filter(lambda s: not s.startswith("-")))


# capsys is drained by readouterr() on every example, so sharing it across examples is sound.
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(["direct", "inverse"]), cli_number, cli_number)
def test_cli_kinematics_with_random_arguments(capsys, which, a, b):
    code = main(["kinematics", which, a, b, "--json"])
    out, err = capsys.readouterr()
    assert code in (0, 2)
    if code == 2:
        assert err.startswith("sipfbm: ") and err.count("\n") == 1
    else:
        import json

        values = json.loads(out)
        assert all(math.isfinite(v) for v in values.values())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(max_size=80))
def test_cli_gains_with_random_parameter_files(capsys, tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "rig.toml"
    path.write_bytes(text.encode("utf-8", errors="replace"))
    code = main(["gains", "--params", str(path), "--json"])
    _, err = capsys.readouterr()
    assert code in (0, 2)
    if code == 2:
        assert err.startswith("sipfbm: ") and err.count("\n") == 1


def test_run_on_comedi_without_comedilib_is_a_one_line_set_up_error(capsys, tmp_path, monkeypatch):
    import sys
    from importlib import resources

    # The machine may have the bindings (CI installs them): make them unimportable for this test.
    for name in ("comedi", "comedi.comedi"):
        monkeypatch.setitem(sys.modules, name, None)
    example = resources.files("sipfbm.realtime").joinpath("calibration-example.toml")
    code, _, err = cli(capsys, "run", "--plant", "comedi", "--calibration", str(example), "--log",
                       tmp_path / "log.csv")
    assert_one_line_error(code, err)
    assert "python3-comedilib" in err
    code, _, err = cli(capsys, "run", "--plant", "comedi")
    assert_one_line_error(code, err)
    assert "--calibration" in err


def test_run_never_overwrites_an_existing_log(capsys, tmp_path):
    log = tmp_path / "run.csv"
    log.write_text("yesterday's experiment\n")
    code, _, err = cli(capsys, "run", "--duration", "0.1", "--log", log)
    assert_one_line_error(code, err)
    assert "exists" in err and log.read_text() == "yesterday's experiment\n"


def test_the_library_raises_its_own_exception_types_for_bad_values():
    # A bad value anywhere in sipfbm raises a SipfbmError subclass (catchable as ValueError too),
    # never a bare ValueError: read the source, every module but the generated one.
    import pathlib

    src = pathlib.Path(sipfbm.__file__).parent
    bare = [f"{path.relative_to(src)}:{n}" for path in src.rglob("*.py") if path.name != "_generated.py"
            for n, line in enumerate(path.read_text().splitlines(), 1) if "raise ValueError(" in line]
    assert bare == []
    assert issubclass(sipfbm.SettingsError, sipfbm.SipfbmError) and issubclass(sipfbm.SettingsError, ValueError)


@pytest.mark.parametrize("call, names", [
    (lambda: sipfbm.lqr(np.zeros((8, 8)), np.zeros((8, 2)), Q=np.eye(3)), "Q must be (8, 8)"),
    (lambda: sipfbm.dlqr(np.zeros((8, 8)), np.zeros((8, 2)), dt=-1e-3), "dt must be a positive"),
    (lambda: sipfbm.SIPFBM(branch=2), "branch must be +1 or -1"),
    (lambda: sipfbm.lqr(*sipfbm.SIPFBM().linearize()[:1], np.zeros((8, 2))), "no stabilizing solution"),
    (lambda: sipfbm.dlqr(*sipfbm.SIPFBM().linearize(), dt=1e5), "overflows at dt = 100000.0 s"),
    (lambda: __import__("sipfbm.export.mjcf", fromlist=["mjcf"]).mjcf(timestep=math.nan), "timestep"),
])
def test_bad_settings_raise_settings_error_naming_the_setting(call, names):
    with pytest.raises(sipfbm.SettingsError, match=re.escape(names)):
        call()


def test_run_never_overwrites_an_existing_run_description(capsys, tmp_path):
    side = tmp_path / "run.csv.json"
    side.write_text('{"run": {"note": "yesterday"}}\n')
    code, _, err = cli(capsys, "run", "--duration", "0.1", "--log", tmp_path / "run.csv")
    assert_one_line_error(code, err)
    assert "run.csv.json" in err and "exists" in err and "yesterday" in side.read_text()
    assert not (tmp_path / "run.csv").exists()


from sipfbm.realtime.runner import rt_throttling  # noqa: E402

RUN_OPTION_RULES = {  # option: is this value acceptable?
    "--duration": lambda v: 1e-3 <= v <= 3600,  # at least the default period; one run at most an hour
    # 10 kHz to 1 Hz, and <= the default duration (10 s); under SCHED_FIFO (the default) with the
    # kernel's RT throttling on, also longer than the default 300 us spin.
    "--period": lambda v: 1e-4 <= v <= 1.0 and not (v <= 3e-4 and rt_throttling() is not None),
    "--cutoff-hz": lambda v: math.isfinite(v) and v > 0,
    "--tau-limit": lambda v: math.isfinite(v) and v > 0,
    "--tilt-limit-deg": lambda v: math.isfinite(v) and math.radians(v) > 0,  # a subnormal deg is 0 rad
    "--watchdog-ms": lambda v: math.isfinite(v) and 0 < v / 1e3 <= 10.0,  # at most 10 s
    "--latency-us": lambda v: math.isfinite(v) and 0 <= v < 800,  # shorter than the read timeout, 0.8 periods
    "--spin-us": lambda v: math.isfinite(v) and 0 <= v < 1e3,  # under 1 ms: allowed with the default SCHED_FIFO
    "--loss": lambda v: 0 <= v < 1,
}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(sorted(RUN_OPTION_RULES)), st.floats(allow_nan=True, allow_infinity=True))
@example("--period", 0.000194)  # under the default 300 us spin: the error names --period too
def test_cli_run_options_with_random_values_are_checked_before_anything_starts(capsys, option, value):
    # --plant comedi without --calibration fails after the option checks and before any loop or
    # log: a bad value must be named, a good one must reach the --calibration error.
    code = main(["run", "--plant", "comedi", "--log", "/nonexistent/never-written.csv", option, repr(value)])
    _, err = capsys.readouterr()
    assert code == 2 and err.startswith("sipfbm: ") and err.count("\n") == 1
    if RUN_OPTION_RULES[option](value):
        assert "--calibration" in err, err
    else:
        assert option in err, err


def test_sweep_refuses_runs_too_long_to_hold_in_the_library_too():
    from sipfbm.sim import sweep as sw

    z0s = sw.random_tilts(2, math.radians(1.0))
    with pytest.raises(sipfbm.SettingsError, match="at most 1e\\+07"):
        sw.sweep(MODEL, sipfbm.LQRController(sipfbm.PAPER_K), z0s, t_final=1e300, dt=1e-3)


LOG_HEADER = "t,q1,phi,theta,q2,tau1,tau2\n"


@pytest.mark.parametrize("content, code, words", [
    (LOG_HEADER, 2, "has no rows"),  # was a numpy warning and the error: three lines
    (LOG_HEADER + "0,0,0,0,1.57,0,0\nabc,def\n", 2, "line 3 has 2 values, the header 7"),  # was two lines
    (LOG_HEADER + "0,0,0,0,1.57,0,0\n0.001,0,zero,0,1.57,0,0\n", 2, "line 3: 'zero' is not a number"),
    ("", 2, "is not a sipfbm run log"),
    (b"\xc4\x80\xff\xfe", 2, "cannot read"),
    (LOG_HEADER + "0,0,0,0,1.57,0,0\n", 0, ""),  # one row: was a matplotlib warning on stderr
])
def test_plot_of_a_bad_or_tiny_log_is_one_line_or_silent(capsys, tmp_path, content, code, words):
    log = tmp_path / "run.csv"
    log.write_bytes(content if isinstance(content, bytes) else content.encode())
    rig = tmp_path / "rig.toml"
    rig.write_text("")  # Table 1: a log without a description needs the rig's parameters
    got, out, err = cli(capsys, "plot", log, "--out", tmp_path / "figs", "--params", rig)
    assert got == code
    if code == 2:
        assert_one_line_error(got, err)
        assert words in err
    else:
        assert err == "" and len(list((tmp_path / "figs").glob("*.png"))) == 4


def test_plot_of_a_log_without_the_rigs_parameters_names_the_option(capsys, tmp_path):
    log = tmp_path / "run.csv"
    log.write_text(LOG_HEADER + "0,0,0,0,1.57,0,0\n")
    got, _, err = cli(capsys, "plot", log, "--out", tmp_path / "figs")
    assert_one_line_error(got, err)
    assert "--params" in err and "records no rig parameters" in err


@pytest.mark.parametrize("call, error, words", [
    (lambda: MODEL.forward_dynamics(np.zeros(8, complex), [0.0, 0.0]), StateError, "z must be real"),  # ComplexWarning
    (lambda: sipfbm.LQRController(sipfbm.PAPER_K)(0.0, np.zeros(7)), StateError, "got shape (7,), expected (8,)"),
    (lambda: sipfbm.simulate(MODEL, PAPER, Z0, True, 1e-3), SettingsError, "t_final must be a positive number"),
])
def test_more_bad_arguments_are_named(call, error, words):
    with pytest.raises(error, match=re.escape(words)):
        call()


def test_numpy_scalars_are_numbers_everywhere():
    run = sipfbm.simulate(MODEL, PAPER, Z0, np.float64(0.05), np.float32(1e-3), substeps=np.int64(2))
    assert run.status == "completed" and len(run.t) == 51
    from sipfbm.realtime.runner import check_timing

    check_timing(np.float32(1.0), np.float64(1e-3))  # no error


@pytest.mark.parametrize("force, arm, words", [
    ((1e6, 0.0), None, "at most 10000 N"), ((0.0, 1e300), None, "at most 10000 N"),
    ((1.0, 0.0), 1e3, "at most 100 m"),
])
def test_implausible_knocks_are_refused(force, arm, words):
    # A 1e6 N knock made solve_ivp overflow (RuntimeWarning) and then blamed the controller for the NaN.
    with pytest.raises(sipfbm.SettingsError, match=words):
        sipfbm.Knock(0.1, 0.01, force, arm=arm)


@pytest.mark.parametrize("dt", [None, 1e-3])
def test_the_largest_knock_ends_in_a_status_without_warnings(dt):
    # RuntimeWarnings are errors in this suite: none may escape a run that blows up.
    knock = sipfbm.Knock(0.1, 0.05, (1e4, -1e4), arm=100.0)
    run = sipfbm.simulate(MODEL, sipfbm.LQRController(sipfbm.PAPER_K), sipfbm.PAPER_EQUILIBRIUM, 1.0, dt,
                          knocks=[knock])
    assert run.status in {"fell", "unreachable", "singular", "non-finite", "stiff"}
    assert np.all(np.isfinite(run.z)) and run.t[-1] < 0.2
