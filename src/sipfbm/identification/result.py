"""The result of an identification: ``Identification`` (its table, predictions, R^2, parameter file, friction)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sipfbm.core.errors import SipfbmError
from sipfbm.core.params import Parameters
from sipfbm.identification.errors import IdentificationError
from sipfbm.identification.logs import Log
from sipfbm.identification.regressor import _STANDARD, BaseParameters, regressor, standard_parameters
from sipfbm.identification.signals import _deriv_settings, derivatives

#: Friction estimates this close to zero (N m s or N m) are zero, whatever their standard error: a
#: frictionless rig's noise-free fit gives -1e-12 with a standard error of 2e-13.
_FRICTION_FLOOR = 1e-9
#: A negative friction whose term is below this fraction of the torques is written as zero.
NEGLIGIBLE_SHARE = 0.01


@dataclass
class Identification:
    """An identified rig: base parameters, their standard errors and the quality of the fit.

    Attributes
    ----------
    base : BaseParameters
    estimate, stderr : numpy.ndarray, shape (r,)
        Base parameters and their standard errors, SI (see :meth:`BaseParameters.describe`).
    condition : float
        Condition number of the weighted regressor with unit-norm columns.
    row_rms : numpy.ndarray, shape (4,)
        RMS residual of each equation (q1, phi, theta, q2 rows), N m.
    n_samples : int
        Samples used (all logs, after trimming).
    params : Parameters
        Geometry used (L, g) and the prior for what the data cannot split.
    settings : dict
        eps, cutoff_hz, friction, window, order.
    share : numpy.ndarray, shape (r,)
        Size of each base parameter's term in the fitted equations: ``|estimate|`` times its column's
        RMS (the norm over the four equations of a sample), over the RMS of the measured torques'
        norm. A friction estimate below zero matters only where its share does.
    lag : (float, float) or None
        The fitted actuator lag and its standard error, s (None: the lag was given, ``settings["T_act"]``).
    offsets : (numpy.ndarray, numpy.ndarray) or None
        The fitted zeros of the pendulum's encoders (phi, theta) and their standard errors, shape (2,),
        rad: the true angle is the logged one plus the offset (None: not fitted).
    """

    base: BaseParameters
    estimate: np.ndarray
    stderr: np.ndarray
    condition: float
    row_rms: np.ndarray
    n_samples: int
    params: Parameters
    settings: dict = field(default_factory=dict)
    share: np.ndarray | None = None
    lag: tuple[float, float] | None = None
    offsets: tuple[np.ndarray, np.ndarray] | None = None

    def table(self) -> list[dict]:
        """One row per base parameter: name, what it is, value, standard error, relative error."""
        return [{"name": n, "combination": d, "value": float(v), "stderr": float(s),
                 "relative_stderr": float(s / abs(v)) if v != 0 else math.inf}
                for n, d, v, s in zip(self.base.names, self.base.describe(), self.estimate, self.stderr)]

    def predict(self, log: Log) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Measured and predicted torques of a log: ``t (m,), tau (m, 2), tau_hat (m, 2)``, s and N m.

        Parameters
        ----------
        log : Log
            Filtered and differentiated with this fit's settings.
        """
        t, q, qd, qdd, tau = derivatives(log, **_deriv_settings(self.settings), T_act=self.settings["T_act"])
        q = q + np.asarray(self.settings["offset"])
        Y = regressor(q, qd, qdd, self.params, eps=self.settings["eps"])[:, :, list(self.base.columns)]
        hat = Y @ self.estimate
        return t, tau, hat[:, [0, 3]]

    def r2(self, log: Log) -> np.ndarray:
        """Coefficient of determination of tau1, tau2 on a log, shape (2,).

        Parameters
        ----------
        log : Log
        """
        _, tau, hat = self.predict(log)
        return 1.0 - ((tau - hat) ** 2).sum(axis=0) / ((tau - tau.mean(axis=0)) ** 2).sum(axis=0)

    def to_parameters(self) -> Parameters:
        """A parameter file's worth: Table-1 fields that reproduce the identified base parameters.

        Each base parameter's representative standard parameter takes what the others grouped with it
        (from the prior, ``self.params``) leave; the physical fields are then solved from the standard
        ones, the split between fields (e.g. I1 against m1 lc1^2, or a rotor against I1) kept from the
        prior. Each friction coefficient fitted is identified alone and written to its field (``b_*``,
        ``Fc_*``, with ``v_s`` the fit's smoothing rate ``eps``). A negative estimate is written as 0
        when it is within three standard errors (plus 1e-9) of zero or when its term is under 1 % of
        the torques (:attr:`share`: zero friction within what the data can tell); otherwise it is refused.

        Returns
        -------
        Parameters

        Raises
        ------
        IdentificationError
            If the identified values give no valid rig (a negative inertia, a centre of mass off its link).
        """
        th = standard_parameters(self.params)
        for i, col in enumerate(self.base.columns):
            others = self.base.K[i].copy()
            others[col] = 0.0
            th[col] = self.estimate[i] - others @ th
        v = dict(zip(_STANDARD, th))
        p = self.params
        lc2, lc3, lcp = v["mx2"] / v["m2"], v["mx3"] / v["m3"], v["mzp"] / v["mp"]
        fields = {"I1": v["zz1"] - p.m1 * p.lc1 ** 2, "I4": v["zz4"] - p.m4 * p.lc4 ** 2,
                  "m2": v["m2"], "lc2": lc2, "I2": v["zz2"] - v["m2"] * lc2 ** 2,
                  "m3": v["m3"], "lc3": lc3, "I3": v["zz3"] - v["m3"] * lc3 ** 2,
                  "mp": v["mp"], "lcp": lcp, "Ipx": v["xxp"] - v["mp"] * lcp ** 2, "Ipz": v["zzp"],
                  "T_act": self.settings["T_act"], **self._friction_fields()}
        try:
            return p.replace(**fields)
        except SipfbmError as exc:
            raise IdentificationError(f"the identified rig cannot be written as a parameter file: {exc}") from None

    def _friction_fields(self) -> dict[str, float]:
        """The fitted friction coefficients as parameter fields (module docstring of :meth:`to_parameters`)."""
        out = {}
        share = dict(zip(self.base.names, self.share if self.share is not None else np.full(len(self.base.names), np.inf)))
        for name, (value, err) in self.friction().items():
            if value < -3.0 * err - _FRICTION_FLOOR and share[name] > NEGLIGIBLE_SHARE:
                raise IdentificationError(
                    f"the identified friction {name} = {value:.3g} is negative beyond its standard error "
                    f"{err:.2g} and {100 * share[name]:.2g} % of the torques: the model does not fit the logs "
                    f"(try --friction none or viscous)")
            out[name] = max(value, 0.0)
        if any(n.startswith("Fc_") for n in out):
            out["v_s"] = float(self.settings["eps"])
        return out

    def friction(self) -> dict[str, tuple[float, float]]:
        """Identified friction coefficients: ``{name: (value, stderr)}``, N m s or N m."""
        return {n: (float(v), float(s)) for n, v, s in zip(self.base.names, self.estimate, self.stderr)
                if n.startswith(("b_", "Fc_"))}
