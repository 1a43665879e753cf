"""Reading results back: a ``trajectory.csv`` of ``sipfbm simulate`` or a run log of ``sipfbm run``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from sipfbm.core.errors import StateError
from sipfbm.core.columns import CSV_COLUMNS, REFERENCE_COLUMNS, TRACKING_CSV_COLUMNS, sidecar_path
from sipfbm.sim.trajectory import Trajectory


def read_run(path: str | Path, params=None) -> Trajectory:
    """The run in ``path``, a ``trajectory.csv`` or a run log, told apart by the header.

    Parameters
    ----------
    path : str or Path
    params : Parameters, optional
        The rig's parameters for a run log that does not record its own.

    Raises
    ------
    StateError
        The file cannot be read, or is neither kind (the message names the line or the reason).
    """
    from sipfbm.core.files import MAX_CSV_BYTES, check_regular

    path = check_regular(path, MAX_CSV_BYTES, StateError, "the run")
    try:
        with path.open(encoding="utf-8-sig") as fh:
            header = fh.readline().strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise StateError(f"cannot read {str(path)!r}: {getattr(exc, 'strerror', None) or exc}") from None
    if header in (",".join(CSV_COLUMNS), ",".join(TRACKING_CSV_COLUMNS)):
        return Trajectory.from_csv(path)
    return read_log(path, params=params)


def read_log(path: str | Path, params=None, z_eq=None) -> Trajectory:
    """A run log of ``sipfbm run`` as a :class:`~sipfbm.sim.trajectory.Trajectory` (for the figures).

    The state is the logged readings and rate estimates; passive angles and the
    base position are recomputed (NaN where a row cannot be assembled); energy
    and loop closure are not logged (NaN). If the run description ``LOG.json``
    is there, its knocks go to ``meta["knocks"]`` (shaded on the figures), its
    summary to ``meta["summary"]``, and a run that did not complete gets
    ``status = "stopped"``, the stop reason as ``message`` and its last time as
    ``t_event``. A log cut mid-line (a full disk, a killed loop) is read up to
    its last complete row; ``meta["rows_dropped"]`` says how many were not.

    A tracking run's log (columns ``xb_ref, yb_ref``,
    :data:`~sipfbm.realtime.log.TRACKING_LOG_COLUMNS`) gives a trajectory with
    its ``reference`` (the figures then include the base path against it and
    the tracking error); a log without those columns whose description records
    a reference (:meth:`~sipfbm.tracking.config.ReferenceSpec.describe`) gets it
    rebuilt at the logged times. The description's reference goes to
    ``meta["reference"]``; one that cannot be rebuilt (another form, a file
    gone) leaves ``reference`` None and says why in
    ``meta["reference_unread"]``.

    Parameters
    ----------
    path : str or Path
        The CSV log.
    params : Parameters, optional
        The rig's parameters, for the passive angles and the base position.
        Default: those the run description records. One of the two is needed:
        a rig's log is never read with Table 1's parameters by default.
    z_eq : array_like, shape (8,), optional
        The equilibrium the errors are taken from (default the paper's; for a
        tracking run, upright at rest where the reference is at the log's end).

    Raises
    ------
    StateError
        The file is not a run log, has no complete row, or its ``LOG.json`` is
        not a valid description.
    SettingsError
        Neither ``params`` nor the description gives the rig's parameters.
    """
    from sipfbm.core import state as S
    from sipfbm.core.files import MAX_CSV_BYTES, check_regular
    from sipfbm.model.dynamics import SIPFBM
    from sipfbm.sim.trajectory import check_times, read_numeric_rows

    path = check_regular(path, MAX_CSV_BYTES, StateError, "the run log")
    with path.open(encoding="utf-8-sig", errors="replace") as fh:
        header = fh.readline().strip().split(",")
    missing = [c for c in ("t",) + S.Q_NAMES + ("tau1", "tau2") if c not in header]
    if missing:
        raise StateError(f"{path} is not a sipfbm run log: no column {missing[0]!r}")
    commanded = tuple(i for i, name in enumerate(header) if name in ("tau1_cmd", "tau2_cmd"))  # NaN: a bad command
    data, dropped = read_numeric_rows(path, len(header), cut_tail=True, any_value=commanded)
    col = {name: i for i, name in enumerate(header)}
    z = np.zeros((data.shape[0], S.N_STATE))
    for i, name in enumerate(S.STATE_NAMES):
        key = name if i < 4 else f"{name}_est"
        if key in col:
            z[:, i] = data[:, col[key]]
    t = data[:, col["t"]]
    check_times(t, path)
    meta, status, message, t_event, recorded = _description(path, t)
    meta["rows_dropped"] = dropped
    if dropped:
        message = (message + "; " if message else "") + f"the log's last line was cut short and is not read ({dropped})"
    rig = _params_of(params, recorded, path)
    obs = SIPFBM(rig).observables(z, strict=False)
    reference = _reference(data, col, t, meta)
    if z_eq is None:
        z_eq = S.PAPER_EQUILIBRIUM.copy() if reference is None else _upright_at_end(reference, rig)
    return Trajectory(t=t, z=z, beta=obs.rho_rhod[:, [1, 5]],
                      tau=data[:, [col["tau1"], col["tau2"]]], base=obs.base, energy=obs.energy * np.nan,
                      closure=obs.closure * np.nan, z_eq=np.asarray(z_eq, float),
                      status=status, message=message, t_event=t_event, meta=meta, reference=reference)


def _reference(data: np.ndarray, col: dict[str, int], t: np.ndarray, meta: dict[str, Any]) -> np.ndarray | None:
    """The reference (n, 2) of a log: its ``xb_ref, yb_ref`` columns, else rebuilt from its description."""
    from collections.abc import Mapping

    from sipfbm.core.errors import SipfbmError
    from sipfbm.tracking.config import spec_from_description

    run = meta.get("run")
    described = run.get("reference") if isinstance(run, Mapping) else None
    if isinstance(described, Mapping):
        meta["reference"] = dict(described)
    if all(c in col for c in REFERENCE_COLUMNS):
        return data[:, [col[c] for c in REFERENCE_COLUMNS]]
    if described is None:
        return None
    try:
        spec = spec_from_description(dict(described) if isinstance(described, Mapping) else described,
                                     f"{meta['log']}.json: run.reference", error=StateError)
        return spec.reference.position(t)
    except (SipfbmError, TypeError, ValueError) as exc:  # another form, or a reference file gone: read on without
        meta["reference_unread"] = str(exc)
        return None


def _upright_at_end(reference: np.ndarray, params) -> np.ndarray:
    """Upright at rest where the reference's last finite point is (the paper's equilibrium if there is none)."""
    from sipfbm.model import kinematics as kin
    from sipfbm.core import state as S
    from sipfbm.core.errors import KinematicsError

    finite = np.flatnonzero(np.isfinite(reference).all(axis=1))
    z = S.PAPER_EQUILIBRIUM.copy()
    if finite.size == 0:
        return z
    try:
        q1, q2 = kin.inverse(*reference[finite[-1]], params, mode="++")
    except KinematicsError:
        return z
    z[S.Q1], z[S.Q2] = q1, q2
    return z


def _params_of(params, recorded, path: Path):
    from sipfbm.core.errors import ParameterError, SettingsError
    from sipfbm.core.params import Parameters

    if params is not None:
        if not isinstance(params, Parameters):
            raise SettingsError(f"params must be a sipfbm.Parameters, got {type(params).__name__}", ("params",))
        return params
    if recorded is None:
        raise SettingsError(f"{path}: the run's description records no rig parameters; give them "
                            "(read_log(..., params=...), or `sipfbm plot --params FILE`)", ("params",))
    try:
        return Parameters.from_dict(recorded, source=f"{path}.json: run.params")
    except ParameterError as exc:
        raise StateError(str(exc)) from None


def _description(path: Path, t: np.ndarray):
    """(meta, status, message, t_event, recorded params or None) from ``LOG.json`` beside ``path``."""
    from collections.abc import Mapping

    from sipfbm.core.files import MAX_TOML_BYTES, read_text
    from sipfbm.scenario.disturbances import Knock
    from sipfbm.core.errors import SipfbmError

    meta: dict[str, Any] = {"log": str(path)}
    side = sidecar_path(path)
    if not side.exists():
        return meta, "completed", "", None, None
    try:
        described = json.loads(read_text(side, MAX_TOML_BYTES, StateError, "run description"))
        run = described.get("run", {})
        summary = described.get("summary")
        knocks = [Knock.from_dict({k: v for k, v in kn.items()}).to_dict() for kn in run.get("knocks") or []]
    except (UnicodeDecodeError, ValueError, AttributeError, TypeError, RecursionError, SipfbmError) as exc:
        raise StateError(f"{side} is not a sipfbm run description ({exc}); move it away to read the log "
                         "alone") from None
    meta["run"] = run
    if knocks:
        meta["knocks"] = knocks
    status, message, t_event = "completed", "", None
    if isinstance(summary, Mapping):
        meta["summary"] = summary
        reason = summary.get("stop_reason", "completed")
        if reason != "completed":
            status, message, t_event = "stopped", str(reason), float(t[-1])
    recorded = run.get("params") if isinstance(run, Mapping) else None
    return meta, status, message, t_event, recorded
