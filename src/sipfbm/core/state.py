"""The state and input layout of the SIP+FBM, written once.

Every other module takes its indices, names and units from here; no other
module indexes a state vector with a bare number.

State ``z`` (the paper's order, Sec. 4.2.1), shape ``(8,)`` or ``(N, 8)``:

=====  ==========  =======  ==========================================================
index  name        unit     meaning
=====  ==========  =======  ==========================================================
0      ``q1``      rad      angle of actuated link 1 at the left base joint (absolute)
1      ``phi``     rad      pendulum angle about the x axis of link 2 (along the link)
2      ``theta``   rad      pendulum angle about the y axis after the phi rotation
3      ``q2``      rad      angle of actuated link 4 at the right base joint (absolute)
4      ``dq1``     rad/s    rate of ``q1``
5      ``dphi``    rad/s    rate of ``phi``
6      ``dtheta``  rad/s    rate of ``theta``
7      ``dq2``     rad/s    rate of ``q2``
=====  ==========  =======  ==========================================================

Input ``tau`` (N m), shape ``(2,)`` or ``(N, 2)``: ``[tau1, tau2]`` on the joints
of ``q1`` and ``q2``.

The pendulum's orientation is ``Rz(q1 + beta1) Rx(phi) Ry(theta)``: its base
frame turns with link 2, whose x axis points along the link; phi = theta = 0 is
upright.

Full (non-minimal) coordinates ``rho`` (Sec. 3.2), shape ``(6,)``:
``[q1, beta1, phi, theta, q2, beta2]``, where ``beta1`` is the angle of link 2
relative to link 1 and ``beta2`` that of link 3 relative to link 4.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np

#: Names of the independent coordinates q, in order.
Q_NAMES: Final = ("q1", "phi", "theta", "q2")
#: Names of the state z = [q, dq], in order.
STATE_NAMES: Final = ("q1", "phi", "theta", "q2", "dq1", "dphi", "dtheta", "dq2")
#: Units of the state entries.
STATE_UNITS: Final = ("rad",) * 4 + ("rad/s",) * 4
#: Names of the inputs.
INPUT_NAMES: Final = ("tau1", "tau2")
#: Names of the full coordinates rho, in the paper's order.
RHO_NAMES: Final = ("q1", "beta1", "phi", "theta", "q2", "beta2")

N_Q: Final = 4
N_STATE: Final = 8
N_INPUT: Final = 2
N_RHO: Final = 6

# Indices into z.
Q1: Final = 0
PHI: Final = 1
THETA: Final = 2
Q2: Final = 3
DQ1: Final = 4
DPHI: Final = 5
DTHETA: Final = 6
DQ2: Final = 7
#: Slice of the positions q in z.
POS: Final = slice(0, 4)
#: Slice of the rates dq in z.
VEL: Final = slice(4, 8)

# Indices into rho.
RHO_Q1: Final = 0
RHO_BETA1: Final = 1
RHO_PHI: Final = 2
RHO_THETA: Final = 3
RHO_Q2: Final = 4
RHO_BETA2: Final = 5
#: Positions in rho of the independent coordinates q, in the order of q
#: (this is alpha(rho) of the paper: q = rho[RHO_OF_Q]).
RHO_OF_Q: Final = (RHO_Q1, RHO_PHI, RHO_THETA, RHO_Q2)
#: Positions in rho of the dependent coordinates beta.
RHO_OF_BETA: Final = (RHO_BETA1, RHO_BETA2)
#: Positions in q of the actuated coordinates (tau1 acts on q1, tau2 on q2).
ACTUATED: Final = (Q1, Q2)

#: The paper's upright equilibrium z_e (Sec. 4.2.1): links form a square.
PAPER_EQUILIBRIUM: Final = np.array([0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0])
PAPER_EQUILIBRIUM.setflags(write=False)


def upright_state(q1: float, q2: float) -> np.ndarray:
    """Upright equilibrium state with the base at joint angles ``(q1, q2)``.

    Parameters
    ----------
    q1, q2 : float
        Actuated joint angles, rad.

    Returns
    -------
    numpy.ndarray, shape (8,)
        ``[q1, 0, 0, q2, 0, 0, 0, 0]``.
    """
    z = np.zeros(N_STATE)
    z[Q1] = q1
    z[Q2] = q2
    return z
