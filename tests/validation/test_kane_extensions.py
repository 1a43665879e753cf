"""The Kane witness with the model extensions: rotors as bodies, friction as joint torques between bodies.

:func:`tests.validation.kane_model.build` with ``extensions=True`` writes the rotors as
rigid bodies turning with links 1 and 4 and the friction as torques at each joint between the
two bodies it connects (nothing of ``sipfbm.symbolic.extensions``); its reduced equations,
solved for qdd, must equal sipfbm's extended forward dynamics at random states, and its
reduced mass matrix must be ``Mbar + diag(Jr1, 0, 0, Jr2)``.
"""

from __future__ import annotations

import numpy as np
import pytest

import sipfbm

from . import kane_model as km
from .test_extensions import RIG, compiled
from .test_second_derivation import FAR_STATE, FAR_TAU, RHO_TO_KANE, random_states


@pytest.fixture(scope="module")
def kane_ext():
    return km.build(extensions=True)


@pytest.mark.parametrize("rig", [RIG, RIG.replace(v_s=0.5, Fc_phi=0.01, b_theta=0.003)], ids=["rig", "soft"])
def test_kane_with_rotors_and_joint_friction_equals_forward_dynamics(kane_ext, rig):
    model = sipfbm.SIPFBM(rig)
    p = km.param_values(rig, extensions=True)
    z, tau = random_states(4242, 15)
    z, tau = np.vstack([z, FAR_STATE]), np.vstack([tau, FAR_TAU])
    worst_a = worst_M = 0.0
    for zi, ti in zip(z, tau):
        rr = model.full_coordinates(zi)
        Mred, Fred, _ = km.reduce(kane_ext, rr[:6][RHO_TO_KANE], rr[6:][RHO_TO_KANE], p, ti)
        want = np.linalg.solve(Mred, Fred)
        got = compiled(rig, zi, ti)
        worst_a = max(worst_a, np.abs(got - want).max() / np.abs(want).max())
        Mbar = model.reduced_matrices(zi).Mbar  # the rig's, rotors included
        worst_M = max(worst_M, np.abs(Mred - Mbar).max() / np.abs(Mbar).max())
    print(f"\n[kane extensions] qdd vs Kane {worst_a:.1e}, Mbar + rotors vs Kane {worst_M:.1e}")
    assert worst_a < 1e-9 and worst_M < 1e-12
