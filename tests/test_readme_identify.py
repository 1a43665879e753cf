"""The README's identification workflow runs as printed and finds the example rig.

The bash block under "Fit the model to your rig" is run in a scratch directory (with the
example rig file where the block expects it and the installed ``sipfbm`` on PATH). What the
README claims of it is then checked against the rig's own parameters: every inertial base
parameter within 2 % and every friction coefficient within 10 % (issue 16's goals; the README
quotes the measured 0.8 % and 1.4 %), the fitted lag within 1 % of 2 ms, validation R^2 above 0.999,
and the LQR designed on the identified file within 0.1 % of the true rig's where Table 1's is
more than 3 % off.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sipfbm
from sipfbm import identification as idn
from sipfbm.identification.fit import _include
from sipfbm.scenario import spec as scenario

ROOT = Path(__file__).resolve().parents[1]


def _workflow_block() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Fit the model to your rig", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the section has one bash block"
    return blocks[0]


@pytest.fixture(scope="module")
def workflow(tmp_path_factory):
    work = tmp_path_factory.mktemp("readme-identify")
    (work / "examples").mkdir()
    shutil.copy(ROOT / "examples" / "identify-rig.toml", work / "examples")
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", _workflow_block()], cwd=work, env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    return work, done.stdout


def test_the_workflow_identifies_the_example_rig(workflow):
    work, stdout = workflow
    truth = scenario.load(str(work / "examples" / "identify-rig.toml")).params
    rig = sipfbm.Parameters.from_toml(work / "rig.toml")
    base = idn.base_parameters(sipfbm.Parameters(), include=_include("both", True))
    rel = dict(zip(base.names, (base.K @ idn.standard_parameters(rig)) / (base.K @ idn.standard_parameters(truth)) - 1))
    print("\n[README identify] " + " ".join(f"{n}={100 * v:+.2f}%" for n, v in rel.items()))
    for name, value in rel.items():
        assert abs(value) < (0.10 if name.startswith(("b_", "Fc_")) else 0.02), (name, value)
    assert rig.T_act == pytest.approx(0.002, rel=0.01)
    r2 = [float(v) for v in re.search(r"R\^2 tau1 ([0-9.]+), tau2 ([0-9.]+)", stdout).groups()]
    assert min(r2) > 0.999, r2
    assert (work / "validation.png").stat().st_size > 10_000


def test_gains_designed_on_the_identified_rig_are_the_true_rigs(workflow):
    work, stdout = workflow
    assert "Linearization at" in stdout              # `sipfbm gains --params rig.toml` ran
    truth = scenario.load(str(work / "examples" / "identify-rig.toml")).params

    def K(p):
        return sipfbm.lqr(*sipfbm.SIPFBM(p).linearize()).K

    K_true = K(truth)
    nz = np.abs(K_true) > 1e-6 * np.abs(K_true).max()
    off = lambda p: float(np.max(np.abs(K(p)[nz] / K_true[nz] - 1)))  # noqa: E731
    assert off(sipfbm.Parameters.from_toml(work / "rig.toml")) < 1e-3
    assert off(sipfbm.Parameters()) > 0.03


def _sipfbm(work, *args, timeout=600):
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    return subprocess.run(["sipfbm", *args], cwd=work, env=env, capture_output=True, text=True, timeout=timeout)


def test_the_lab_scores_and_runs_controllers_on_the_identified_rig(workflow):
    """The rest of a lab's flow on what identify wrote: score on it, run it at 1 kHz, train on it, plan on it."""
    import json

    work, _ = workflow
    rig = work / "rig.toml"
    # score: the benchmark's controllers designed on the identified rig, run on it (lag included)
    done = _sipfbm(work, "benchmark", "dlqr", "--params", str(rig), "--criteria", "tilt,mismatch",
                   "--runs-per-criterion", "16", "-o", "board", "--no-figure", "--json")
    assert done.returncode == 0, done.stderr
    board = json.loads((work / "board" / "benchmark.json").read_text())
    assert 0.0 <= board["controllers"]["dlqr"]["overall"] <= 1.0, board["controllers"]
    # run at 1 kHz: the simulated rig is the identified one, the controller designed on it
    done = _sipfbm(work, "run", "--plant", "sim", "--params", str(rig), "--controller", "dlqr", "--duration", "1",
                   "--log", "run.csv", "--json")
    summary = json.loads(done.stdout)
    assert done.returncode in (0, 1) and summary["cycles"] > 0, done.stderr  # 1: a watchdog stop on a busy machine
    # train: the environment simulates the identified rig (its friction, rotors and lag)
    gym = pytest.importorskip("gymnasium", reason="the environments need the [rl] extra")
    import sipfbm.envs  # noqa: F401  (registers the environments)

    env = gym.make("sipfbm/Balance-v0", params=str(rig))
    assert env.unwrapped.config.params == sipfbm.Parameters.from_toml(rig)
    env.reset(seed=1)
    _, reward, *_ = env.step(np.zeros(2, dtype=np.float32))
    assert 0.0 <= reward <= 1.0
    # plan and NMPC: the CasADi model has no lag state, so the identified lag is refused by name, in one line
    done = _sipfbm(work, "plan", "127,127", "137,127", "-o", "move.npz", "--params", str(rig))
    assert done.returncode == 2 and "T_act" in done.stderr and done.stderr.count("\n") == 1, done.stderr
