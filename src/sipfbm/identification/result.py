"""The result of an identification: ``Identification`` (its table, predictions, R^2, report, parameter file)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sipfbm.core.errors import SipfbmError
from sipfbm.core.outputs import write_text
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

    def validate(self, log: Log) -> dict:
        """The fit checked on a log held out: ``{"log": its name, "r2": [R^2 of tau1, tau2]}`` (:meth:`r2`).

        What :meth:`to_dict` and :meth:`report` take as ``validation``.

        Parameters
        ----------
        log : Log
        """
        return {"log": log.name, "r2": self.r2(log).tolist()}

    def to_dict(self, *, validation: dict | None = None, figure: str | None = None,
                parameter_file: str | None = None) -> dict:
        """JSON-ready report, what ``sipfbm identify --json`` prints (through ``sipfbm.core.outputs.dumps``).

        Keys: ``base_parameters`` (:meth:`table`), ``condition_number``, ``identifiable_alone`` (standard
        parameters that are base parameters by themselves), ``fields_alone`` (Table-1 fields identifiable
        alone), ``fixed`` (standard parameters kept from the prior), ``samples``, ``row_rms_Nm`` (:attr:`row_rms`),
        ``validation`` (as given, or None), ``actuator_lag_s`` (``value``, ``fitted``, ``stderr``: None
        when given) and ``encoder_offsets_rad`` (``phi``, ``theta``, ``stderr``; None when not fitted);
        then ``figure`` and ``parameter_file`` when given.

        Parameters
        ----------
        validation : dict, optional
            The fit on a log held out (:meth:`validate`).
        figure : str, optional
            Where a figure of the validation was written.
        parameter_file : str, optional
            Where the parameter file was written (:meth:`save`).
        """
        out = {"base_parameters": self.table(), "condition_number": self.condition,
               "identifiable_alone": list(self.base.alone()), "fields_alone": list(self.base.physical_alone()),
               "fixed": list(self.settings["fixed"]), "samples": self.n_samples,
               "row_rms_Nm": self.row_rms.tolist(), "validation": validation,
               "actuator_lag_s": {"value": self.settings["T_act"], "fitted": self.lag is not None,
                                  "stderr": None if self.lag is None else self.lag[1]},
               "encoder_offsets_rad": None if self.offsets is None else
               {"phi": float(self.offsets[0][0]), "theta": float(self.offsets[0][1]),
                "stderr": [float(v) for v in self.offsets[1]]}}
        if figure is not None:
            out["figure"] = figure
        if parameter_file is not None:
            out["parameter_file"] = parameter_file
        return out

    def report(self, *, validation: dict | None = None, parameter_file: str | None = None) -> list[str]:
        """The report as text lines, what ``sipfbm identify`` prints.

        The table of base parameters, then the condition number, what is identifiable alone, the lag
        (fitted, or given when not zero), the encoder offsets (when fitted), the validation and the
        parameter file.

        Parameters
        ----------
        validation : dict, optional
            The fit on a log held out (:meth:`validate`); no line without it.
        parameter_file : str, optional
            Where the parameter file was written; no line without it.
        """
        lines = [f"{'base parameter (combination of the rig fields)':48s} {'value (SI)':>13s}    {'std. error'}"]
        lines += [f"{row['combination']:48s} {row['value']: .6e} +- {row['stderr']:.2e}" for row in self.table()]
        lines.append(f"condition number  {self.condition:.4g} (weighted regressor, unit-norm columns)")
        lines.append(f"alone             {', '.join(self.base.alone()) or 'none'}; "
                     f"Table-1 fields alone: {', '.join(self.base.physical_alone()) or 'none'}; fixed: "
                     f"{', '.join(self.settings['fixed']) or 'none'}")
        if self.lag is not None:
            lines.append(f"actuator lag      {self.lag[0]: .6e} +- {self.lag[1]:.2e} s (fitted)")
        elif self.settings["T_act"]:
            lines.append(f"actuator lag      {self.settings['T_act']:.6g} s (given)")
        if self.offsets is not None:
            (phi, theta), (se_phi, se_theta) = (math.degrees(v) for v in self.offsets[0]), \
                (math.degrees(v) for v in self.offsets[1])
            lines.append(f"encoder offsets   phi {phi:+.4f} +- {se_phi:.1e} deg, theta {theta:+.4f} +- "
                         f"{se_theta:.1e} deg (true = logged + offset)")
        if validation is not None:
            r2 = validation["r2"]
            lines.append(f"validation        {validation['log']}: R^2 tau1 {r2[0]:.5f}, tau2 {r2[1]:.5f}")
        if parameter_file is not None:
            lines.append(f"parameter file    {parameter_file}")
        return lines

    def to_toml(self, *, sources: Sequence[str] = ()) -> str:
        """The parameter file's text: :meth:`to_parameters` as TOML, then comments.

        The comments say which logs it comes from, each friction estimate (and whether its field holds
        it), the lag and the encoder offsets.

        Parameters
        ----------
        sources : sequence of str
            The names of the logs fitted, for the file's comment.

        Raises
        ------
        IdentificationError
            As :meth:`to_parameters`.
        """
        head = "# identified by sipfbm identify" + (" from: " + ", ".join(sources) if sources else "")
        return self.to_parameters().to_toml() + head + "\n" \
            + "\n".join(self._friction_lines() + self._lag_and_offset_lines()) + "\n"

    def save(self, path: str | Path, *, sources: Sequence[str] = ()) -> Path:
        """Write the parameter file (:meth:`to_toml`) through a temporary file and a rename.

        Parameters
        ----------
        path : str or Path
        sources : sequence of str
            The names of the logs fitted, for the file's comment.

        Returns
        -------
        Path

        Raises
        ------
        IdentificationError
            As :meth:`to_parameters` (nothing is written).
        OutputError
            If the file cannot be written (the file there before is intact).
        """
        return write_text(path, self.to_toml(sources=sources))

    def _friction_lines(self) -> list[str]:
        """The parameter file's comments on each friction estimate."""
        lines = []
        for name, (value, se) in self.friction().items():
            held = "written as 0: a negative estimate within 3 standard errors or under 1 % of the torques" \
                if value < 0 else "the field above holds the estimate"
            lines.append(f"# {name}: estimate {value:.3g}, standard error {se:.3g} ({held})")
        return lines

    def _lag_and_offset_lines(self) -> list[str]:
        """The parameter file's comments on the lag and the encoder offsets."""
        if self.lag is None:
            lines = [f"# T_act: given ({self.settings['T_act']:.6g} s), not fitted"]
        else:
            lines = [f"# T_act: fitted {self.lag[0]:.6g} s, standard error {self.lag[1]:.3g} s"]
        if self.offsets is not None:
            (phi, theta), (se_phi, se_theta) = self.offsets
            lines.append(f"# encoder offsets fitted (true angle = logged + offset; add them to your calibration's "
                         f"encoder offsets): phi {phi:.6g} rad (+- {se_phi:.2g}), theta {theta:.6g} rad "
                         f"(+- {se_theta:.2g})")
        return lines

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
