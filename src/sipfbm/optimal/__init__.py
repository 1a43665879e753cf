"""Optimal control of the SIP+FBM with CasADi (the ``[optimal]`` extra): model, plans, TVLQR, NMPC.

* :mod:`.model`: the reduced dynamics ``f(z, tau, p)`` as CasADi functions,
  generated from the SymPy derivation (``casadi_generated.py``), with their
  AD linearization and an RK4 step;
* :mod:`.plan`: point-to-point base moves by multiple shooting and IPOPT
  (fixed time with minimum effort, or minimum time), with torque, tilt and
  singularity-margin constraints; results saved as ``.npz``;
* :mod:`.tvlqr`: time-varying LQR along a plan, a controller of the usual protocol;
* :mod:`.nmpc`: nonlinear MPC (IPOPT, warm-started) and its real-time-iteration
  variant, with solve-time statistics and an LQR fallback when a solve is late.

Importing this package imports nothing heavy; CasADi is imported by the
functions that need it (:func:`sipfbm.optimal.deps.require_casadi`).
"""

from __future__ import annotations
