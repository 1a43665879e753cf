"""References (issue 11): derivatives against finite differences, rest at both ends, files, refusals."""

import math

import numpy as np
import pytest

from sipfbm import Parameters
from sipfbm.tracking import references as R
from sipfbm.core.errors import SettingsError

P = Parameters()
REFS = {
    "hold": R.Hold((0.127, 0.127)),
    "step": R.Step((0.06, 0.08), (0.2, 0.12), 2.0, start=0.3),
    "line": R.Line((0.06, 0.08), (0.2, 0.12), 3.0, ramp=0.8, start=0.2),
    "circle": R.Circle((0.127, 0.127), 0.03, 4.0, cycles=1.5, ramp=2.0, phase=0.3, start=0.5),
    "figure-eight": R.FigureEight((0.127, 0.1), (0.09, 0.05), 6.0, cycles=1, ramp=3.0),
    "file": R.SplinePath(np.linspace(0, 4, 9), np.column_stack([0.1 + 0.02 * np.sin(np.linspace(0, 4, 9)),
                                                                 0.12 + 0.01 * np.linspace(0, 4, 9) ** 2 / 16])),
}


@pytest.mark.parametrize("name", sorted(REFS))
def test_derivatives_match_finite_differences(name):
    ref = REFS[name]
    rng = np.random.default_rng(11)
    t = rng.uniform(ref.start - 0.5, ref.end + 0.5, 200)
    h = 1e-5
    s, sp, sm = ref.evaluate(t), ref.evaluate(t + h), ref.evaluate(t - h)
    for low, high in ((0, 1), (1, 2), (2, 3)):
        fd = (sp[low] - sm[low]) / (2 * h)
        scale = max(1e-9, np.abs(s[high]).max())
        # (the jerk of a Step jumps at its ends: skip samples within h of them)
        ok = np.all(np.abs(t[:, None] - np.array([ref.start, ref.end])[None]) > 2 * h, axis=1)
        np.testing.assert_allclose(fd[ok], s[high][ok], atol=1e-5 * scale + 1e-9, err_msg=f"{name} d{low}")


@pytest.mark.parametrize("name", sorted(REFS))
def test_rest_at_both_ends_and_holds_outside(name):
    ref = REFS[name]
    for t in (ref.start - 1.0, ref.start, ref.end, ref.end + 1.0):
        s = ref.evaluate(t)
        np.testing.assert_allclose(s.velocity, 0, atol=1e-12)
        np.testing.assert_allclose(s.acceleration, 0, atol=1e-9)
    np.testing.assert_allclose(ref.position(ref.start - 1), ref.position(ref.start), atol=1e-15)
    np.testing.assert_allclose(ref.position(ref.end + 1), ref.position(ref.end), atol=1e-15)


def test_shapes_and_closed_forms():
    c = REFS["circle"]
    assert c.end == pytest.approx(0.5 + 1.5 * 4.0 + 2.0)
    t = np.linspace(3.0, 6.0, 7)  # cruise: |p - c| = r, |a| = r w^2
    s = c.evaluate(t)
    assert s.position.shape == (7, 2)
    np.testing.assert_allclose(np.linalg.norm(s.position - c.center, axis=1), 0.03, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(s.acceleration, axis=1), 0.03 * (2 * math.pi / 4) ** 2, rtol=1e-12)
    st = REFS["step"]
    np.testing.assert_allclose(st.position(st.end), (0.2, 0.12))
    peak = np.abs(st.evaluate(np.linspace(st.start, st.end, 20001)).acceleration[:, 0]).max()
    assert peak == pytest.approx(5.7735 * 0.14 / 4.0, rel=1e-3)  # minimum-jerk: 10/sqrt(3) D / T^2
    np.testing.assert_allclose(REFS["file"].position(REFS["file"].t_samples), REFS["file"].xy_samples, atol=1e-12)


def test_feasible_references_pass():
    for name, ref in REFS.items():
        R.check_reference(ref, P)


@pytest.mark.parametrize("ref, reason", [
    (R.Circle((0.127, 0.127), 0.2, 4.0), "unreachable"),
    (R.Line((0.127, 0.1), (0.127, 0.219), 3.0), "serial"),
    (R.Line((0.127, 0.1), (0.127, 0.0), 3.0), "parallel"),
    (R.Line((0.2, 0.1), (0.2, 0.0), 3.0), "branch"),
    (R.Circle((0.127, 0.127), 0.03, 0.5), "lean"),
])
def test_infeasible_references_are_refused_naming_where_and_when(ref, reason):
    with pytest.raises(R.InfeasibleReferenceError) as info:
        R.check_reference(ref, P)
    exc = info.value
    assert exc.reason == reason and exc.settings == ("reference",)
    assert ref.start <= exc.t <= ref.end
    np.testing.assert_allclose(exc.position, ref.position(exc.t), atol=1e-12)
    assert f"t = {exc.t:.3f} s" in str(exc) and "mm" in str(exc) and "\n" not in str(exc)


@pytest.mark.parametrize("text, words", [
    ("x,y\n", "header"),
    ("t,xb,yb\n0,0.1,0.1\n1,0.1,0.1\n", "at least 6"),
    ("t,xb,yb\n" + "".join(f"{t},0.1,0.1\n" for t in (0, 1, 2, 2, 3, 4)), "increase strictly"),
    ("t,xb,yb\n" + "".join(f"{t},0.1,nan\n" for t in range(6)), "not finite"),
    ("t,xb,yb\n" + "".join(f"{t},0.1\n" for t in range(6)), "2 values"),
    ("t,xb,yb\n" + "".join(f"{t},a,b\n" for t in range(6)), "not three numbers"),
])
def test_bad_reference_files(tmp_path, text, words):
    path = tmp_path / "ref.csv"
    path.write_text(text)
    with pytest.raises(SettingsError, match=words) as info:
        R.read_csv(path)
    assert info.value.settings == ("reference",) and "\n" not in str(info.value)


def test_a_reference_file_out_of_reach_is_refused(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text("t,xb,yb\n" + "".join(f"{t},{0.1 + 0.05 * t},0.12\n" for t in range(6)))
    ref = R.read_csv(path)
    with pytest.raises(R.InfeasibleReferenceError, match="out of reach"):
        R.check_reference(ref, P)


def test_bad_arguments():
    with pytest.raises(SettingsError, match="radius"):
        R.Circle((0.1, 0.1), -1.0, 4.0)
    with pytest.raises(SettingsError, match="point"):
        R.Hold((0.1,))
    with pytest.raises(SettingsError, match="ramp"):
        R.Line((0.1, 0.1), (0.2, 0.1), 1.0, ramp=0.8)
    with pytest.raises(SettingsError, match="finite"):
        REFS["circle"].evaluate(np.nan)


@pytest.mark.parametrize("name", sorted(REFS))
def test_the_loops_table_is_the_reference_to_its_interpolation_bound(name):
    """Linear interpolation every h: error <= max|a| h^2 / 8, before, during and after the move."""
    ref = REFS[name]
    table = R.Tabulated(ref, step=1e-3)
    t = np.concatenate([np.random.default_rng(5).uniform(ref.start - 1, ref.end + 1, 2000), [ref.start, ref.end]])
    got = np.array([table.at(x) for x in t])
    a_max = np.abs(ref.evaluate(R.sample_times(ref, 1e-4)).acceleration).max()
    assert np.abs(got - ref.position(t)).max() <= a_max * 1e-6 / 8 + 1e-15
    short = R.Tabulated(ref, step=1e-3, until=ref.start + 0.3 * (ref.end - ref.start))  # exact past the table
    np.testing.assert_allclose([short.at(x) for x in t], ref.position(t), atol=a_max * 1e-6 / 8 + 1e-15)
    assert all(math.isnan(v) for v in table.at(math.nan))
    with pytest.raises(SettingsError, match="Reference"):
        R.Tabulated([0.1, 0.1])


def test_a_long_references_table_is_bounded_and_coarser():
    ref = R.Circle((0.127, 0.127), 0.03, 4.0, cycles=900)  # an hour
    table = R.Tabulated(ref, step=1e-3)
    assert table._x.size == R.MAX_TABLE_POINTS
    h = (ref.end - ref.start) / (R.MAX_TABLE_POINTS - 1)
    t = np.random.default_rng(2).uniform(ref.start, ref.end, 3000)
    bound = 0.03 * (2 * math.pi / 4.0) ** 2 * h**2 / 8
    err = np.abs(np.array([table.at(x) for x in t]) - ref.position(t)).max()
    assert err <= bound * 1.01 and bound < 4e-6


def test_a_move_shorter_than_the_checks_step_does_not_slip_between_its_samples(capsys):
    # 50 mm in 1 ms (a 0.25 ms ramp): between two 1 ms samples the check saw nothing; it ran at 704 N m.
    from sipfbm.cli.commands import main
    from sipfbm.tracking.references import InfeasibleReferenceError, Line, check_reference

    fast = Line((0.100, 0.127), (0.150, 0.127), 0.001, start=0.5)
    with pytest.raises(InfeasibleReferenceError, match="needs a lean of about"):
        check_reference(fast, Parameters())
    code = main(["track", "line", "--from-mm", "100", "127", "--to-mm", "150", "127", "--duration", "0.001",
                 "--out", "/nonexistent/never-written"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "infeasible" in err, err
