"""The CasADi model (plan, TVLQR, the NMPC) carries Table 1's terms: a rig with more is refused by name.

Before, such a rig was planned and controlled as if it had no friction, rotors or lag: the
linearization came out equal to Table 1's to 2e-14 while the rig's own differs by 11.9.
"""

import numpy as np
import pytest

pytest.importorskip("casadi", reason="the CasADi model needs the [optimal] extra")

import sipfbm  # noqa: E402
from sipfbm import Parameters, state as S  # noqa: E402
from sipfbm.cli import main  # noqa: E402
from sipfbm.errors import ParameterError  # noqa: E402
from sipfbm.optimal import model  # noqa: E402

RIG = Parameters(b_q1=0.05, b_q2=0.05, Jr1=4e-4, Jr2=4e-4)


def test_the_rigs_own_linearization_differs_from_table_1s():
    # why a silent fallback would be wrong: the rig's A is far from Table 1's
    A_rig = sipfbm.SIPFBM(RIG).linearize()[0]
    A_table = sipfbm.SIPFBM().linearize()[0]
    assert np.abs(A_rig - A_table).max() > 1.0


@pytest.mark.parametrize("call", [
    lambda: model.linearize(S.PAPER_EQUILIBRIUM, np.zeros(2), RIG),
    lambda: __import__("sipfbm.optimal.nmpc", fromlist=["NMPCController"]).NMPCController(RIG),
    lambda: __import__("sipfbm.optimal.plan", fromlist=["plan_move"]).plan_move((0.127, 0.127), (0.137, 0.127), RIG),
])
def test_every_user_of_the_casadi_model_refuses_an_extended_rig_by_name(call):
    with pytest.raises(ParameterError, match="'b_q1' = 0.05 N m s/rad: plan, TVLQR and the NMPC") as info:
        call()
    assert info.value.names == ("b_q1", "b_q2", "Jr1", "Jr2")


def test_table_1_is_taken_as_before():
    assert np.array_equal(model.parameter_vector(Parameters()), Parameters().as_array())


@pytest.mark.parametrize("args", [["plan", "127,127", "137,127", "-o", "{d}/p.npz", "--params", "{rig}"],
                                  ["run", "--controller", "nmpc", "--params", "{rig}", "--duration", "0.1", "--log",
                                   "{d}/o"]])
def test_the_commands_say_so_in_one_line(capsys, tmp_path, args):
    rig = tmp_path / "rig.toml"
    RIG.save_toml(rig)
    code = main([a.format(d=tmp_path, rig=rig) for a in args])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "do not model viscous friction" in err, err
    assert not (tmp_path / "p.npz").exists() and not (tmp_path / "o").exists()
