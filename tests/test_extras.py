"""One error for every extra: a hidden package makes each extra's entry point raise MissingExtraError,
whose message names the extra and the distribution, and which is still the type its callers caught before.

A package is hidden with ``monkeypatch.setitem(sys.modules, name, None)``: its import then raises ImportError.
"""

import importlib
import subprocess
import sys

import pytest

from sipfbm.cli.commands import main
from sipfbm.core.errors import SettingsError, SipfbmError
from sipfbm.core.extras import MissingExtraError, install_hint, missing_message, require


def _hide(monkeypatch, *names):
    for name in names:
        monkeypatch.setitem(sys.modules, name, None)


def _forget(monkeypatch, package):
    """Drop ``package`` and its submodules from ``sys.modules`` (put back after the test), so it imports again."""
    for name in [n for n in sys.modules if n == package or n.startswith(package + ".")]:
        monkeypatch.delitem(sys.modules, name)


def _one_line_rc2(capsys, argv) -> str:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sipfbm: ") and "\n" not in err, err
    return err


# ---- the helper -----------------------------------------------------------------------------------

def test_require_of_a_module_that_does_not_exist_names_the_extra_and_the_distribution():
    with pytest.raises(MissingExtraError) as info:
        require("sipfbm_no_such_module.sub", extra="viz", purpose="a test", dist="no-such-dist")
    exc = info.value
    assert str(exc) == "a test needs no-such-dist, which is not installed: pip install 'sipfbm[viz]'"
    assert exc.missing == "no-such-dist"
    assert isinstance(exc, ImportError) and isinstance(exc, SipfbmError)
    assert exc.__cause__ is None and exc.__suppress_context__  # one line, not the import's traceback


def test_require_names_the_import_by_default_and_returns_an_installed_module(monkeypatch):
    with pytest.raises(MissingExtraError, match=r"^x needs sipfbm_no_such_module, .*'sipfbm\[rl\]'$") as info:
        require("sipfbm_no_such_module.sub", extra="rl", purpose="x")
    assert info.value.missing == "sipfbm_no_such_module"
    assert require("json", extra="rl", purpose="x") is importlib.import_module("json")
    _hide(monkeypatch, "json")
    with pytest.raises(MissingExtraError, match="json"):
        require("json", extra="rl", purpose="x")


def test_the_message_comes_from_one_place():
    assert install_hint("symbolic") == "pip install 'sipfbm[symbolic]'"
    assert missing_message("p", "d", "e") == "p needs d, which is not installed: pip install 'sipfbm[e]'"


# ---- [optimal] CasADi ------------------------------------------------------------------------------

def test_optimal_without_casadi(monkeypatch):
    from sipfbm.optimal.deps import OptionalDependencyError, require_casadi
    from sipfbm.optimal.execute import plan_controller

    _hide(monkeypatch, "casadi")
    with pytest.raises(OptionalDependencyError) as info:
        require_casadi("TVLQR")
    assert isinstance(info.value, MissingExtraError) and info.value.missing == "CasADi"
    assert str(info.value) == "TVLQR needs CasADi, which is not installed: pip install 'sipfbm[optimal]'"
    with pytest.raises(MissingExtraError, match=r"^running a plan \(TVLQR\) needs CasADi, .*'sipfbm\[optimal\]'$"):
        plan_controller(None, 0.001)  # said before the plan is looked at


def test_plan_move_without_casadi_in_a_fresh_process():
    # A fresh process: one that has built a solver keeps it, and CasADi hidden under it would crash.
    code = ("import sys; sys.modules['casadi'] = None\n"
            "from sipfbm.core.extras import MissingExtraError\n"
            "from sipfbm.optimal.deps import OptionalDependencyError\n"
            "from sipfbm.optimal.plan import plan_move\n"
            "try:\n    plan_move((0.097, 0.127), (0.157, 0.127))\n"
            "except OptionalDependencyError as exc:\n"
            "    assert isinstance(exc, MissingExtraError) and isinstance(exc, ImportError)\n"
            "    print(exc.missing, '|', exc)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    missing, said = proc.stdout.strip().split(" | ")
    assert missing == "CasADi" and said.endswith("needs CasADi, which is not installed: pip install 'sipfbm[optimal]'")


# ---- [viz] MuJoCo, imageio-ffmpeg, Pillow ----------------------------------------------------------

@pytest.mark.parametrize("name, dist, purpose", [("imageio_ffmpeg", "imageio-ffmpeg", "MP4 output"),
                                                 ("PIL.Image", "Pillow", "GIF output"),
                                                 ("mujoco", "mujoco", "rendering")])
def test_viz_require_is_a_viz_error_and_a_missing_extra_error(monkeypatch, name, dist, purpose):
    from sipfbm.viz.deps import MissingVizPackage, VizError, require as viz_require

    _hide(monkeypatch, name.split(".")[0], name)
    with pytest.raises(VizError) as info:
        viz_require(name, purpose)
    exc = info.value
    assert isinstance(exc, MissingVizPackage) and isinstance(exc, MissingExtraError) and isinstance(exc, ImportError)
    assert str(exc) == f"{purpose} needs {dist}, which is not installed: pip install 'sipfbm[viz]'"
    assert exc.missing == dist


def test_viz_entry_points_without_their_packages(monkeypatch, tmp_path):
    import numpy as np

    import sipfbm.viz.render as render
    from sipfbm.viz.deps import VizError
    from sipfbm.viz.video import write_gif, write_mp4

    frames = [np.zeros((16, 16, 3), dtype=np.uint8)]
    _hide(monkeypatch, "imageio_ffmpeg", "PIL", "PIL.Image", "mujoco")
    with pytest.raises(VizError) as info:
        write_mp4(frames, tmp_path / "x.mp4", fps=10, width=16, height=16)
    assert isinstance(info.value, MissingExtraError) and info.value.missing == "imageio-ffmpeg"
    with pytest.raises(VizError) as info:
        write_gif(frames, tmp_path / "x.gif", fps=10)
    assert isinstance(info.value, MissingExtraError) and info.value.missing == "Pillow"
    monkeypatch.setattr(render, "_chosen", None)
    with pytest.raises(VizError) as info:  # said before any back end's probe (each would fail for it)
        render.RigRenderer()
    assert isinstance(info.value, MissingExtraError) and info.value.missing == "mujoco"
    assert "pip install 'sipfbm[viz]'" in str(info.value)
    assert not list(tmp_path.iterdir())


# ---- [rl] Gymnasium --------------------------------------------------------------------------------

def test_envs_without_gymnasium(monkeypatch):
    pytest.importorskip("gymnasium")
    importlib.import_module("sipfbm.envs")  # its first import registered the environments; it imports again below

    _forget(monkeypatch, "sipfbm.envs")
    _hide(monkeypatch, "gymnasium")
    with pytest.raises(ImportError) as info:  # what ``except ImportError`` around the import caught before
        importlib.import_module("sipfbm.envs")
    exc = info.value
    assert isinstance(exc, MissingExtraError) and exc.missing == "Gymnasium"
    assert "pip install 'sipfbm[rl]'" in str(exc) and "sipfbm.envs" in str(exc)


def test_render_without_mujoco_is_dependency_not_installed_and_missing_extra(monkeypatch):
    gym = pytest.importorskip("gymnasium")
    import sipfbm.viz.render as render
    from sipfbm.envs import BalanceEnv

    env = BalanceEnv(render_mode="rgb_array")
    env.reset(seed=0)
    _hide(monkeypatch, "mujoco")
    monkeypatch.setattr(render, "_chosen", None)
    try:
        with pytest.raises(gym.error.DependencyNotInstalled) as info:
            env.render()
    finally:
        env.close()
    exc = info.value
    assert isinstance(exc, MissingExtraError) and exc.missing == "mujoco"
    assert str(exc) == "render_mode='rgb_array' needs mujoco, which is not installed: pip install 'sipfbm[viz]'"


# ---- [distributed] Dask ----------------------------------------------------------------------------

def test_dask_engine_without_distributed(monkeypatch):
    from sipfbm.benchmark.engine import DaskExecutor, probe_scheduler

    _hide(monkeypatch, "distributed")
    executor = DaskExecutor(local_workers=2)  # the settings are checked without Dask
    with pytest.raises(MissingExtraError) as info:
        executor.__enter__()
    exc = info.value
    assert not isinstance(exc, SettingsError)  # a missing package, not a setting
    assert exc.missing == "dask.distributed"
    assert str(exc) == ("the Dask engine needs dask.distributed, which is not installed: "
                        "pip install 'sipfbm[distributed]'")
    with pytest.raises(MissingExtraError, match=r"pip install 'sipfbm\[distributed\]'"):
        probe_scheduler("tcp://127.0.0.1:1", 1.0)


def test_local_dask_cluster_without_cryptography(monkeypatch):
    pytest.importorskip("distributed")
    from sipfbm.benchmark.engine import DaskExecutor

    _hide(monkeypatch, "cryptography")
    executor = DaskExecutor(local_workers=2)
    with pytest.raises(MissingExtraError) as info:
        executor.__enter__()
    assert info.value.missing == "cryptography" and "pip install 'sipfbm[distributed]'" in str(info.value)
    assert executor._cluster is None and executor._client is None  # nothing started


def test_cli_benchmark_without_distributed_is_one_line_rc_2(monkeypatch, capsys, tmp_path):
    _hide(monkeypatch, "distributed")
    out = tmp_path / "b"
    err = _one_line_rc2(capsys, ["benchmark", "paper", "--dask-local", "2", "--runs-per-criterion", "8",
                                 "-o", str(out)])
    assert "dask.distributed" in err and "pip install 'sipfbm[distributed]'" in err


# ---- [symbolic] SymPy ------------------------------------------------------------------------------

def test_symbolic_without_sympy(monkeypatch):
    _forget(monkeypatch, "sipfbm.symbolic")
    _hide(monkeypatch, "sympy")
    with pytest.raises(ImportError) as info:
        importlib.import_module("sipfbm.symbolic.codegen")
    exc = info.value
    assert isinstance(exc, MissingExtraError) and exc.missing == "SymPy"
    assert "pip install 'sipfbm[symbolic]'" in str(exc)


def test_cli_codegen_without_sympy_is_one_line_rc_2(monkeypatch, capsys):
    _forget(monkeypatch, "sipfbm.symbolic")
    _hide(monkeypatch, "sympy")
    err = _one_line_rc2(capsys, ["codegen", "--check"])
    assert err == "sipfbm: sipfbm codegen needs SymPy, which is not installed: pip install 'sipfbm[symbolic]'"
