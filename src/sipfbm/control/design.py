"""The named controllers of scenarios and commands: ``paper``, ``lqr``, ``dlqr``, ``zero``."""

from __future__ import annotations

from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters
from sipfbm.control.controllers import LQRController, ZeroController
from sipfbm.control.lqr import PAPER_K, dlqr, lqr

#: The gain choices :func:`design_controller` knows.
GAINS = ("paper", "lqr", "dlqr", "zero")


def design_controller(gains: str, params: Parameters, dt: float | None = None,
                      tau_limit: float | None = None) -> LQRController:
    """The controller named ``gains`` for the rig ``params``.

    Parameters
    ----------
    gains : {"paper", "lqr", "dlqr", "zero"}
        ``paper``: the printed gains; ``lqr``: continuous LQR designed at
        ``params`` with the paper's Q, G; ``dlqr``: discrete LQR on the ZOH
        model at ``dt`` (1 ms when None); ``zero``: no torque.
    params : Parameters
        The rig the design is for (``paper`` and ``zero`` do not depend on it).
    dt : float or None
        Sampling period of the discrete design, s.
    tau_limit : float, optional
        Torque saturation of the controller, N m (None: none).

    Returns
    -------
    LQRController
        A :class:`~sipfbm.control.controllers.ZeroController` for ``zero``.

    Raises
    ------
    SettingsError
        An unknown ``gains`` (``exc.settings == ("gains",)``), or a bad ``dt`` / ``tau_limit``.
    """
    from sipfbm.model.dynamics import SIPFBM

    if gains not in GAINS:
        raise SettingsError(f"gains must be one of {', '.join(GAINS)}, got {gains!r}", ("gains",))
    if gains == "zero":
        return ZeroController()
    if gains == "paper":
        K = PAPER_K
    else:
        A, B = SIPFBM(params).linearize()
        K = lqr(A, B).K if gains == "lqr" else dlqr(A, B, 1e-3 if dt is None else dt).K
    return LQRController(K, tau_limit=tau_limit)
