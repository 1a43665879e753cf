"""Simulation results: the :class:`Trajectory` object, its summary and its CSV form."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.columns import CSV_COLUMNS, REFERENCE_COLUMNS, TRACKING_CSV_COLUMNS

#: Tilt band of the settling time, rad (0.5 deg).
SETTLING_BAND = math.radians(0.5)


def tilt(z: np.ndarray) -> np.ndarray:
    """The pendulum's tilt, ``max(|phi|, |theta|)``, rad.

    Parameters
    ----------
    z : numpy.ndarray, shape (8,) or (n, 8)
        State(s), see :mod:`sipfbm.core.state`.

    Returns
    -------
    numpy.ndarray, shape () or (n,)
    """
    z = np.asarray(z)
    return np.maximum(np.abs(z[..., S.PHI]), np.abs(z[..., S.THETA]))


def settling_index(tilts: np.ndarray, band: float = SETTLING_BAND) -> int | None:
    """The first sample from which the tilt stays within ``band`` to the end; None if the last is outside.

    Parameters
    ----------
    tilts : numpy.ndarray, shape (n,)
        Tilt at each sample, rad (:func:`tilt`).
    band : float
        Tilt band, rad.

    Returns
    -------
    int or None
    """
    outside = np.flatnonzero(np.asarray(tilts) > band)
    if outside.size == 0:
        return 0
    last = int(outside[-1])
    return None if last == len(tilts) - 1 else last + 1


def read_numeric_csv(path: str | Path, columns: int) -> np.ndarray:
    """The numeric rows of a CSV file with one header line, as an (n, columns) array.

    Parameters
    ----------
    path : str or Path
    columns : int
        How many values each row must have.

    Raises
    ------
    StateError
        If a row has another number of values or a value is not a number (the
        message names the line), or the file has no rows.
    """
    return read_numeric_rows(path, columns)[0]


def read_numeric_rows(path: str | Path, columns: int, *, cut_tail: bool = False,
                      any_value: tuple[int, ...] = ()) -> tuple[np.ndarray, int]:
    """Like :func:`read_numeric_csv`, optionally forgiving a last line cut short.

    Parameters
    ----------
    path : str or Path
    columns : int
        How many values each row must have.
    cut_tail : bool
        A log whose writer stopped mid-line (a full disk, a killed process) ends
        in an incomplete line without a newline: with ``cut_tail``, that one line
        is dropped instead of refused.
    any_value : tuple of int
        Columns where NaN and infinities are accepted (a run log's commanded torques: what a
        faulty controller asked for, which the supervisor refused).

    Returns
    -------
    rows : numpy.ndarray, shape (n, columns)
    dropped : int
        Lines dropped (0 or 1).
    """
    from sipfbm.core.files import MAX_CSV_BYTES, check_regular
    from sipfbm.core.errors import StateError

    path = check_regular(path, MAX_CSV_BYTES, StateError, "the CSV file")
    with path.open("rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(max(0, size - 1))
        ends_cut = size > 0 and fh.read(1) != b"\n"
    drop_last = cut_tail and ends_cut  # no newline at the end: the last line is incomplete, whatever it parses to
    rows = []
    line = 1
    last: tuple[int, list[str]] | None = None
    try:
        with path.open(encoding="utf-8-sig", newline="") as fh:
            reader = csv.reader(fh)
            next(reader, None)
            for line, row in enumerate(reader, start=2):
                if not row:
                    continue
                if last is not None:
                    rows.append(_numbers(last[1], columns, path, last[0], any_value))
                last = (line, row)
            if last is not None and not drop_last:
                rows.append(_numbers(last[1], columns, path, last[0], any_value))
    except csv.Error as exc:
        raise StateError(f"{path}: line {line + 1} is not CSV ({exc})") from None
    except UnicodeDecodeError as exc:
        raise StateError(f"{path} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise StateError(f"cannot read {str(path)!r}: {exc.strerror or exc}") from None
    if not rows:
        raise StateError(f"{path} has no rows" + (" (its only line is cut short)" if drop_last and last else ""))
    return np.array(rows, dtype=float), int(drop_last and last is not None)


#: Largest magnitude of a value read from a CSV: far past any angle, rate, time or torque of a run;
#: beyond it a plot's axes cannot be drawn.
CSV_VALUE_MAX = 1e12


def _numbers(row: list[str], columns: int, path: Path, line: int, any_value: tuple[int, ...] = ()) -> list[float]:
    from sipfbm.core.errors import StateError

    if len(row) != columns:
        raise StateError(f"{path}: line {line} has {len(row)} values, the header {columns}")
    try:
        values = [float(v) for v in row]
    except ValueError:
        bad = next(v for v in row if not _is_number(v))
        raise StateError(f"{path}: line {line}: {bad[:20]!r} is not a number") from None
    for i, (v, text) in enumerate(zip(values, row)):
        if not (math.isfinite(v) and abs(v) <= CSV_VALUE_MAX) and i not in any_value:
            raise StateError(f"{path}: line {line}: {text[:20]!r} is not a finite number of at most "
                             f"{CSV_VALUE_MAX:g} in magnitude")
    return values


def check_times(t: np.ndarray, path) -> None:
    """Refuse a run whose times go back (rows reversed, shuffled or spliced), naming the first such row.

    Equal times are allowed (two readings of one state of a rig's tick).

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        The first column, s.
    path : str or Path
        The file, for the message.

    Raises
    ------
    StateError
        ``FILE: line 7: t = 0.004 s comes before the previous row's 0.005 s (a run's rows are in time order)``.
    """
    from sipfbm.core.errors import StateError

    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise StateError(f"{path}: line {i + 2}: t = {t[i]:.6g} s comes before the previous row's {t[i - 1]:.6g} s "
                         "(a run's rows are in time order)")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


class Trajectory:
    """A simulated (or logged) run.

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
        Time, s.
    z : numpy.ndarray, shape (n, 8)
        True state, see :mod:`sipfbm.core.state`.
    beta : numpy.ndarray, shape (n, 2)
        Passive angles beta1, beta2, rad.
    tau : numpy.ndarray, shape (n, 2)
        Torques applied to the joints of q1, q2 at each time, N m (after
        saturation and delay; for sampled control, held over the sample).
    base : numpy.ndarray, shape (n, 2)
        Pendulum base position (xb, yb), m.
    energy : numpy.ndarray, shape (n,)
        Total mechanical energy, J.
    closure : numpy.ndarray, shape (n,)
        Loop-closure residual ``|gamma(rho)|_inf``, m.
    z_eq : numpy.ndarray, shape (8,)
        The controller's set point (the errors are z_eq - z, as in the paper).
    status : str
        ``"completed"``, ``"fell"``, ``"singular"``, ``"unreachable"``,
        ``"non-finite"`` or ``"stiff"``.
    message : str
        What happened, in words.
    t_event : float or None
        Time of the event that stopped the run, s.
    y : numpy.ndarray or None, shape (n, 8)
        What the controller saw (quantized, noisy angles and estimated rates), if
        sampled with a measurement model.
    meta : dict
        Free-form description of the run (scenario, gains, dt, wall time, ...).
    model : SIPFBM or None
        The model the derived quantities are computed from when they are not given.
    reference : numpy.ndarray or None, shape (n, 2)
        For a tracking run, the reference's base position (xb_ref, yb_ref) at each time, m; its
        CSV has the columns :data:`TRACKING_CSV_COLUMNS` and its summary a ``tracking`` entry.

    Notes
    -----
    ``beta``, ``base``, ``energy`` and ``closure`` may be left out when a
    ``model`` is given: they are then computed from ``z`` on first use, in one
    compiled pass (a sweep or an optimizer that needs only ``z`` and ``tau``
    does not pay for them).
    """

    def __init__(self, t, z, tau, beta=None, base=None, energy=None, closure=None, *, z_eq=None,
                 status: str = "completed", message: str = "", t_event: float | None = None, y=None,
                 meta: dict[str, Any] | None = None, model=None, reference=None) -> None:
        self.t = t
        self.reference = None if reference is None else np.asarray(reference, dtype=float).reshape(-1, 2)
        self.z = z
        self.tau = tau
        self.z_eq = S.PAPER_EQUILIBRIUM.copy() if z_eq is None else np.asarray(z_eq, float)
        self.status = status
        self.message = message
        self.t_event = t_event
        self.y = y
        self.meta = {} if meta is None else meta
        self._model = model
        self._derived = {"beta": beta, "base": base, "energy": energy, "closure": closure}
        if model is None and any(v is None for v in self._derived.values()):
            missing = [k for k, v in self._derived.items() if v is None]
            raise TypeError(f"Trajectory needs {', '.join(missing)} or a model to compute them from")

    def _get(self, name: str) -> np.ndarray:
        if self._derived[name] is None:
            obs = self._model.observables(np.ascontiguousarray(self.z), strict=False)
            for key, value in (("beta", obs.rho_rhod[:, list(S.RHO_OF_BETA)]), ("base", obs.base),
                               ("energy", obs.energy), ("closure", obs.closure)):
                if self._derived[key] is None:
                    self._derived[key] = value
        return self._derived[name]

    beta = property(lambda self: self._get("beta"), doc="Passive angles (n, 2), rad.")
    base = property(lambda self: self._get("base"), doc="Base position (xb, yb) (n, 2), m.")
    energy = property(lambda self: self._get("energy"), doc="Total energy (n,), J.")
    closure = property(lambda self: self._get("closure"), doc="Loop-closure residual (n,), m.")

    def __repr__(self) -> str:
        return (f"Trajectory(n={len(self.t)}, t=[{self.t[0]:g}, {self.t[-1]:g}] s, status={self.status!r})"
                if len(self.t) else "Trajectory(n=0)")

    @property
    def errors(self) -> np.ndarray:
        """Position errors as the paper defines them, desired minus actual: ``z_eq[q] - q``, (n, 4), rad."""
        return self.z_eq[S.POS] - self.z[:, S.POS]

    @property
    def tilt(self) -> np.ndarray:
        """``max(|phi|, |theta|)`` at each time, rad, shape (n,): :func:`tilt`."""
        return tilt(self.z)

    def settling_time(self, band: float = SETTLING_BAND) -> float | None:
        """First time after which the tilt stays within ``band`` (rad), s; None if it never settles.

        Parameters
        ----------
        band : float
            Tilt band, rad (default 0.5 deg).
        """
        i = settling_index(self.tilt, band)
        return None if i is None else float(self.t[i])

    def summary(self) -> dict[str, Any]:
        """The figures a lab reads first, as a JSON-ready dict (angles in degrees)."""
        settle = self.settling_time()
        final_err = self.errors[-1]
        wall = self.meta.get("wall_time_s")
        duration = float(self.t[-1] - self.t[0]) if len(self.t) else 0.0
        return {
            "status": self.status,
            "message": self.message,
            "t_event": self.t_event,
            "duration_s": duration,
            "settling_time_s": settle,
            "peak_tilt_deg": float(np.degrees(self.tilt.max())),
            "peak_torque_Nm": float(np.abs(self.tau).max()) if self.tau.size else 0.0,
            "final_error_deg": {name: float(np.degrees(e)) for name, e in zip(S.Q_NAMES, final_err)},
            "energy_initial_J": float(self.energy[0]),
            "energy_final_J": float(self.energy[-1]),
            "max_closure_residual_m": float(self.closure.max()),
            "wall_time_s": wall,
            "real_time_factor": (duration / wall) if wall else None,
            **({"tracking": self.tracking_summary()} if self.reference is not None else {}),
        }

    @property
    def tracking_error(self) -> np.ndarray:
        """Base position minus the reference's, (n, 2), m; raises AttributeError for a run without a reference."""
        if self.reference is None:
            raise AttributeError("this run has no reference (not a tracking run)")
        return self.base - self.reference

    def tracking_summary(self, after: float | None = None) -> dict[str, Any]:
        """RMS and peak tracking error of the base, in mm, over the run and after ``after`` s.

        Parameters
        ----------
        after : float, optional
            Start of the second window, s (default: the reference's start plus its spin-up, from
            ``meta["reference"]["ramp"]`` when recorded; else the whole run).

        Returns
        -------
        dict
            ``rms_error_mm``, ``peak_error_mm`` (whole run), ``rms_error_after_mm``,
            ``peak_error_after_mm`` and ``after_s``; the error is ``|base - reference|``.
        """
        err = np.hypot(*self.tracking_error.T)
        if after is None:
            ref = self.meta.get("reference", {}) if isinstance(self.meta, dict) else {}
            ramp = ref.get("ramp")
            after = float(ref.get("start_s", 0.0) + ramp) if ramp is not None else float(self.t[0])
        late = self.t >= after
        late = late if late.any() else np.ones_like(late)

        def rms(e):
            return float(1e3 * np.sqrt(np.mean(e**2))) if e.size else None

        return {"rms_error_mm": rms(err), "peak_error_mm": float(1e3 * err.max()) if err.size else None,
                "rms_error_after_mm": rms(err[late]), "peak_error_after_mm": float(1e3 * err[late].max()),
                "after_s": float(after)}

    def to_csv(self, path: str | Path) -> Path:
        """Write the trajectory as CSV with the header :data:`CSV_COLUMNS`; returns the path.

        The file is written under a temporary name and renamed into place: a
        failed write leaves the file that was there intact.

        Parameters
        ----------
        path : str or Path

        Raises
        ------
        OutputError
            The file cannot be written (the message names it).
        """
        from sipfbm.core.outputs import Staged

        path = Path(path)
        with Staged(path.parent) as staged:
            staged.write(path.name, self._write_csv)
            staged.commit()
        return path

    @property
    def csv_columns(self) -> tuple[str, ...]:
        """The header of this run's CSV: :data:`CSV_COLUMNS`, plus :data:`REFERENCE_COLUMNS` for a tracking run."""
        return CSV_COLUMNS if self.reference is None else TRACKING_CSV_COLUMNS

    def _write_csv(self, fh) -> None:
        parts = [self.t, self.z, self.beta, self.tau, self.base]
        data = np.column_stack(parts + ([self.reference] if self.reference is not None else []))
        # What csv.writer writes for these rows (no field needs quoting), at a third of its cost:
        # the shortest repr that reads back to the same float, "\r\n" after each row.
        fh.write(",".join(self.csv_columns) + "\r\n")
        fh.write("".join(",".join(map(repr, row)) + "\r\n" for row in data.tolist()))

    def save(self, outdir: str | Path, *, figures: bool = True, title: str | None = None,
             extra: dict[str, Any] | None = None, painter=None) -> tuple[dict[str, Any], list[Path]]:
        """Write ``trajectory.csv``, ``summary.json`` and (optionally) the figures into ``outdir``, all or none.

        Every file is staged under a temporary name and renamed into place only
        when all were written; a run that fails to write leaves the previous
        run's files in ``outdir`` intact and consistent. Without figures, the
        figures of an earlier run there are removed (they would not be this run's).

        Parameters
        ----------
        outdir : str or Path
            Created if missing.
        figures : bool
            Draw the figures of :meth:`plot`.
        title : str, optional
            Title in front of each figure's.
        extra : dict, optional
            Added to the summary (e.g. the scenario's name).
        painter : sipfbm.analysis.painter.Painter, optional
            Draws the figures (in a process started before the run); default: drawn here.

        Returns
        -------
        summary : dict
            :meth:`summary` with ``extra`` and ``files``.
        files : list of Path

        Raises
        ------
        OutputError
            A file cannot be written (the message names it).
        """
        from sipfbm.analysis import plots
        from sipfbm.core.outputs import Staged, dumps

        summary = {**self.summary(), **(extra or {})}
        keys = plots.figure_keys(self)
        names = ["trajectory.csv", "summary.json"] + ([f"{k}.png" for k in keys] if figures else [])
        summary["files"] = [str(Path(outdir) / n) for n in names]
        with Staged(outdir, manifest=True) as staged:
            staged.write("trajectory.csv", self._write_csv)
            staged.write_text("summary.json", dumps({k: v for k, v in summary.items() if k != "files"},
                                                    indent=2) + "\n")
            if figures:
                from sipfbm.analysis.painter import png_figures

                pngs = png_figures(self, title) if painter is None else painter.draw(self, title)
                for key, png in pngs.items():
                    staged.write(f"{key}.png", lambda fh, png=png: fh.write(png), binary=True)
            stale = [k for k in plots.ALL_FIGURE_KEYS if not (figures and k in keys)]
            files = staged.commit(remove=tuple(f"{k}.png" for k in stale))
        return summary, files

    @classmethod
    def from_csv(cls, path: str | Path, z_eq=None) -> "Trajectory":
        """Read a CSV written by :meth:`to_csv` (energy and closure are not stored: NaN).

        A tracking run's CSV (header :data:`TRACKING_CSV_COLUMNS`) gives a trajectory with its ``reference``.

        Parameters
        ----------
        path : str or Path
        z_eq : array_like, shape (8,), optional
            The set point the errors are taken from (default the paper's).

        Raises
        ------
        StateError
            If the file has no rows, or a row is not as many numbers as the header has columns
            (the message names the line).
        """
        from sipfbm.core.files import MAX_CSV_BYTES, check_regular
        from sipfbm.core.errors import StateError

        path = check_regular(path, MAX_CSV_BYTES, StateError, "the CSV file")
        try:
            with open(path, encoding="utf-8-sig") as fh:
                header = tuple(fh.readline().strip().split(","))
        except (OSError, UnicodeDecodeError) as exc:
            raise StateError(f"cannot read {str(path)!r}: {exc}") from None
        tracking = header == TRACKING_CSV_COLUMNS
        data = read_numeric_csv(path, len(TRACKING_CSV_COLUMNS if tracking else CSV_COLUMNS))
        n = data.shape[0]
        t = data[:, 0]
        check_times(t, path)
        z = data[:, 1:9]
        return cls(t=t, z=z, beta=data[:, 9:11], tau=data[:, 11:13], base=data[:, 13:15],
                   energy=np.full(n, np.nan), closure=np.full(n, np.nan),
                   z_eq=S.PAPER_EQUILIBRIUM.copy() if z_eq is None else np.asarray(z_eq, float),
                   reference=data[:, 15:17] if tracking else None)

    def plot(self, outdir: str | Path | None = None, *, title: str | None = None):
        """Figures in the style of the paper (Figs. 6-11) and the base path.

        With ``outdir``, writes PNG files there (staged and renamed into place
        together) and returns their paths; without, returns the matplotlib
        figures. See :mod:`sipfbm.analysis.plots`.

        Parameters
        ----------
        outdir : str or Path, optional
        title : str, optional
            Name of the run, in front of each figure's title.
        """
        from sipfbm.analysis import plots
        from sipfbm.core.outputs import Staged

        figs = plots.figures(self, title=title)
        if outdir is None:
            return figs
        with Staged(outdir) as staged:
            for key, fig in figs.items():
                staged.write(f"{key}.png", lambda fh, fig=fig: fig.savefig(fh, format="png", dpi=plots.DPI),
                             binary=True)
            return staged.commit()
