"""The numeric SIP+FBM model: forward dynamics, energy, full coordinates (Sec. 3.2, eq. (13)).

The heavy lifting is in compiled kernels (:mod:`sipfbm.engine.kernels`, numba), loaded
on the first call; the state layout is :mod:`sipfbm.core.state`.
"""

from __future__ import annotations

import functools
from types import ModuleType
from typing import NamedTuple

import numpy as np

from sipfbm.core import state as S
from sipfbm.model.evaluate import evaluate
from sipfbm.core.errors import ParameterError, SettingsError, SingularityError, StateError, UnreachableError
from sipfbm.core.params import Parameters
from sipfbm.core.stops import StopCode

_kernels_module: ModuleType | None = None


def _k() -> ModuleType:
    global _kernels_module
    if _kernels_module is None:
        from sipfbm.engine import kernels as _kernels

        _kernels_module = _kernels
    return _kernels_module


class ReducedMatrices(NamedTuple):
    """The reduced model (13) at a state: ``Mbar qdd + Cbar qd + gbar = taubar``.

    Attributes
    ----------
    Mbar : numpy.ndarray, shape (4, 4)
        Reduced inertia matrix ``R^T M R``, kg m^2 (mixed units).
    Cbar : numpy.ndarray, shape (4, 4)
        Reduced Coriolis/centrifugal matrix ``R^T (C R + M Rdot)``.
    gbar : numpy.ndarray, shape (4,)
        Reduced gravity vector ``R^T g``, N m.
    """

    Mbar: np.ndarray  #: (4, 4) reduced inertia matrix, kg m^2 (mixed units)
    Cbar: np.ndarray  #: (4, 4) reduced Coriolis/centrifugal matrix
    gbar: np.ndarray  #: (4,) reduced gravity vector, N m


class Observables(NamedTuple):
    """Quantities derived from states (rows), see :meth:`SIPFBM.observables`.

    Attributes
    ----------
    rho_rhod : numpy.ndarray, shape (N, 12)
        ``[q1, beta1, phi, theta, q2, beta2]`` (rad) and their rates (rad/s).
    energy : numpy.ndarray, shape (N,)
        Total energy K + U, J.
    closure : numpy.ndarray, shape (N,)
        Loop-closure residual ``max|gamma(rho)|``, m.
    base : numpy.ndarray, shape (N, 2)
        Pendulum base position (xb, yb), m.
    """

    rho_rhod: np.ndarray  #: (N, 12) [q1, beta1, phi, theta, q2, beta2] (rad) and their rates (rad/s)
    energy: np.ndarray  #: (N,) total energy K + U, J
    closure: np.ndarray  #: (N,) loop-closure residual max|gamma(rho)|, m
    base: np.ndarray  #: (N, 2) pendulum base position (xb, yb), m


class FullMatrices(NamedTuple):
    """The full-coordinate model (7) at ``rho, rhod``.

    Attributes
    ----------
    M : numpy.ndarray, shape (6, 6)
        Inertia matrix.
    C : numpy.ndarray, shape (6, 6)
        Coriolis matrix (Christoffel symbols).
    g : numpy.ndarray, shape (6,)
        Gravity vector.
    D : numpy.ndarray, shape (2, 6)
        Constraint Jacobian.
    Ddot_rhod : numpy.ndarray, shape (2,)
        Velocity term of the acceleration-level constraint.
    R : numpy.ndarray, shape (6, 4)
        Projection matrix.
    Rdot : numpy.ndarray, shape (6, 4)
        Its time derivative.
    """

    M: np.ndarray  #: (6, 6) inertia matrix
    C: np.ndarray  #: (6, 6) Coriolis matrix (Christoffel symbols)
    g: np.ndarray  #: (6,) gravity vector
    D: np.ndarray  #: (2, 6) constraint Jacobian
    Ddot_rhod: np.ndarray  #: (2,) velocity term of the acceleration-level constraint
    R: np.ndarray  #: (6, 4) projection matrix
    Rdot: np.ndarray  #: (6, 4) its time derivative


def _one_line(a) -> str:
    """An array in one line (messages are printed as single lines by the CLI)."""
    return np.array2string(np.asarray(a, dtype=float), precision=6, separator=", ", max_line_width=10**6)


def _nonfinite_result(z: np.ndarray, tau: np.ndarray | None, where: str, what: str | None = None) -> str:
    """The message of a finite input whose result overflowed (inf or NaN in the floating point)."""
    if what is None:
        what = "the accelerations overflow" if tau is not None else "the rates or the energy overflow"
    inputs = f"z = {_one_line(z)}" + ("" if tau is None else f", tau = {_one_line(tau)}")
    return f"non-finite result ({what}) at {inputs}{where}"


def _raise_status(status: int, z: np.ndarray, tau: np.ndarray | None = None, row: int | None = None) -> None:
    where = "" if row is None else f" (row {row})"
    zs = _one_line(z)
    if status == StopCode.NONFINITE:
        if tau is not None and not np.all(np.isfinite(tau)):
            raise StateError(f"non-finite input tau = {_one_line(tau)}{where}")
        if not np.all(np.isfinite(z)):
            raise StateError(f"non-finite state z = {zs}{where}")
        raise StateError(_nonfinite_result(z, tau, where))
    if status == StopCode.UNREACHABLE:
        raise UnreachableError(
            f"the five-bar cannot assemble at q1 = {float(z[S.Q1])!r}, q2 = {float(z[S.Q2])!r} rad{where}: "
            "the elbows are more than 2 L apart"
        )
    if status == StopCode.SINGULAR:
        raise SingularityError(
            f"links 2 and 3 are collinear at q1 = {float(z[S.Q1])!r}, q2 = {float(z[S.Q2])!r} rad{where} "
            "(parallel singularity: the passive rates are undefined)"
        )
    if status == StopCode.NOT_PD:
        raise SingularityError(f"reduced inertia matrix is not positive definite at z = {zs}{where}")
    raise RuntimeError(f"unknown kernel status {status}")  # pragma: no cover


_F8 = np.dtype(np.float64)
_SHAPE_Z = (S.N_STATE,)
_STRIDE = (_F8.itemsize,)


def _bad_out(out, shape) -> None:
    what = (f"{type(out).__name__} of dtype {out.dtype}, shape {out.shape}" if isinstance(out, np.ndarray)
            else type(out).__name__)
    raise SettingsError(f"out must be a writable C-contiguous float64 array of shape {shape}, got {what}", ("out",))


def _as_states(z, name: str = "z", width: int = S.N_STATE) -> tuple[np.ndarray, bool]:
    if np.iscomplexobj(z):
        raise StateError(f"{name} must be real, got a complex array")
    try:
        arr = np.asarray(z, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StateError(f"{name} must be a numeric array, got {z!r}") from exc
    if arr.ndim == 1 and arr.shape[0] == width:
        return arr, True
    if arr.ndim == 2 and arr.shape[1] == width:
        return arr, False
    raise StateError(f"{name} must have shape ({width},) or (N, {width}), got {arr.shape}")


class SIPFBM:
    """Spherical inverted pendulum on a five-bar mechanism, reduced to q = [q1, phi, theta, q2].

    Parameters
    ----------
    params : Parameters, optional
        Physical parameters (default: Table 1 of the paper).
    branch : {1, -1}, optional
        Assembly branch of the five-bar used to recover the passive angles from
        (q1, q2): the sign of sin(psi2 - psi1). The paper's configuration is +1.

    Raises
    ------
    ParameterError
        If ``params`` is not a :class:`~sipfbm.core.params.Parameters` (a dict, a
        path, ...); the message names its type.
    SettingsError
        If ``branch`` is not +1 or -1.

    Notes
    -----
    State ``z`` and input ``tau`` follow :mod:`sipfbm.core.state`:

    ===== ========= ======= =====  ======== ======
    index name      unit    index  name     unit
    ===== ========= ======= =====  ======== ======
    0     q1        rad     4      dq1      rad/s
    1     phi       rad     5      dphi     rad/s
    2     theta     rad     6      dtheta   rad/s
    3     q2        rad     7      dq2      rad/s
    ===== ========= ======= =====  ======== ======

    ``tau = [tau1, tau2]``, N m, on the joints of q1 and q2. The pendulum's
    orientation is ``Rz(q1 + beta1) Rx(phi) Ry(theta)`` (phi about the axis of
    link 2, theta about the y axis that follows).
    """

    def __init__(self, params: Parameters | None = None, *, branch: int = 1) -> None:
        if params is None:
            params = Parameters()
        if not isinstance(params, Parameters):
            raise ParameterError(f"SIPFBM: argument 'params' must be a sipfbm.Parameters, got {type(params).__name__}")
        if branch not in (1, -1):
            raise SettingsError(f"branch must be +1 or -1, got {branch!r}")
        self.params = params
        self.branch = int(branch)
        self._p = params.as_array()
        self._p.setflags(write=False)
        self._extended = params.extended
        self._fast = None  # the single-state evaluator (compiled entry and work area), on first use

    def __repr__(self) -> str:
        return f"SIPFBM(params={self.params!r}, branch={self.branch})"

    @property
    def parameter_array(self) -> np.ndarray:
        """Table 1's parameters as the compiled kernels take them: (18,), SI units, read-only.

        Returns
        -------
        numpy.ndarray, shape (18,)
            :meth:`sipfbm.Parameters.as_array` of :attr:`params`, made once.
        """
        return self._p

    def __getstate__(self) -> dict:
        """The model without its compiled single-state entry (rebuilt on first use after unpickling).

        Returns
        -------
        dict
        """
        return {**self.__dict__, "_fast": None}

    # ----------------------------------------------------------- dynamics
    def forward_dynamics(self, z, tau, out: np.ndarray | None = None) -> np.ndarray:
        """State derivative of the reduced nonlinear model (13).

        Parameters
        ----------
        z : array_like, shape (8,) or (N, 8)
            State(s), see :mod:`sipfbm.core.state`.
        tau : array_like, shape (2,) or (N, 2)
            Joint torques [tau1, tau2], N m.
        out : numpy.ndarray, optional
            Receives the result (float64, C-contiguous, writable, the shape of
            ``z``) and is returned; default a new array. Left as it was when
            the call raises.

        Returns
        -------
        numpy.ndarray, shape like ``z``
            ``[qd, qdd]``, rad/s and rad/s^2.

        Raises
        ------
        StateError
            Wrong shape or non-finite entries; or a non-finite result from
            finite inputs ("non-finite result (the accelerations overflow) at
            z = ..., tau = ..."), e.g. rates of 1e155 rad/s or torques of
            1e308 N m: no NaN or inf is ever returned.
        UnreachableError, SingularityError
            The five-bar cannot assemble, or links 2 and 3 are collinear.
        SettingsError
            ``out`` of the wrong type, dtype, shape or layout, or read-only.

        Notes
        -----
        A single state given as float64 arrays of shapes (8,) and (2,) takes
        a fast path: one compiled call into the model's preallocated work
        area, with the checks (shape, finiteness, a non-finite result) made
        by type tests and by the kernel's status (1.0-1.3 us, about 0.3 x
        MuJoCo's ``mj_forward``: ``benchmarks/bench_mujoco.py``). Other
        inputs are converted first; the result is the same (bit for bit, as
        a row of a batch).

        For (N, 8) states each row has a status inside the compiled kernel;
        the call raises for the first row that is not OK, naming it
        (``"... (row n)"``), and returns nothing for the others: a batch is
        all good or an error, as everywhere in this module
        (:meth:`observables` with ``strict=False`` is the per-state
        alternative, with NaN rows).
        """
        # strides == (8,): 1-D and contiguous; with the sizes, shapes (8,) and (2,).
        if (type(z) is np.ndarray and type(tau) is np.ndarray and z.dtype is _F8 and tau.dtype is _F8
                and z.strides == _STRIDE and tau.strides == _STRIDE and z.size == S.N_STATE
                and tau.size == S.N_INPUT):
            fast = self._fast
            if fast is not None and out is None:  # the common case, written out (a call costs 0.1 us)
                out = np.empty(S.N_STATE)
                if not fast(z, tau, out):
                    return out
                out = None
            return self._forward_one(z, tau, out)
        z, single = _as_states(z)
        tau, tau_single = _as_states(tau, "tau", S.N_INPUT)
        if single:
            if not tau_single:
                raise StateError(f"tau must have shape (2,) for a single state, got {tau.shape}")
            return self._forward_one(np.ascontiguousarray(z), np.ascontiguousarray(tau), out)
        return self._forward_batch(z, tau, tau_single, out)

    def _check_assembly(self, z: np.ndarray) -> None:
        """Raise as :meth:`forward_dynamics` where the rig cannot assemble at ``z`` (C-contiguous (8,)), for any rig.

        Table 1's kernel decides for a rig with extensions too: the closure, the singularities and the
        inertia's definiteness do not depend on friction, rotors (positive) or a lag.
        """
        fast = self._fast or functools.partial(_k().forward_one_entry(), self._p, self.branch)
        tau = np.zeros(S.N_INPUT)
        status = fast(z, tau, np.empty(S.N_STATE))
        if status:
            _raise_status(int(status), z, tau)

    def _extended_entry(self):
        """``f(z, tau, out) -> status`` of the extended model (friction, rotors), ``tau`` the applied torque.

        The simulator's own compiled step (:func:`sipfbm.engine.simloop.forward_ext`) with no force on the
        pendulum: one model for ``forward_dynamics`` and every simulated path. The actuator lag acts
        between command and applied torque, so it has no place here.
        """
        from sipfbm.engine import simloop as _simloop

        x = np.array(self.params.extensions())
        no_force = np.zeros(3)

        def entry(z, tau, out):
            return _simloop.forward_ext(z, tau, no_force, 0.0, self._p, x, self.branch, out)

        return entry

    def _forward_one(self, z: np.ndarray, tau: np.ndarray, out: np.ndarray | None) -> np.ndarray:
        """z, tau: C-contiguous float64 (8,) and (2,) arrays."""
        fast = self._fast
        if fast is None:
            fast = self._fast = (self._extended_entry() if self._extended
                                 else functools.partial(_k().forward_one_entry(), self._p, self.branch))
        if out is None:
            out = np.empty(S.N_STATE)
        elif not (type(out) is np.ndarray and out.dtype is _F8 and out.shape == _SHAPE_Z and out.strides == _STRIDE
                  and out.flags.writeable):
            _bad_out(out, (S.N_STATE,))
        status = fast(z, tau, out)
        if status:
            _raise_status(int(status), z, tau)
        return out

    def _forward_batch(self, z, tau, tau_single, out) -> np.ndarray:
        if tau_single:
            tau = np.broadcast_to(tau, (z.shape[0], S.N_INPUT))
        if tau.shape[0] != z.shape[0]:
            raise StateError(f"z has {z.shape[0]} rows but tau has {tau.shape[0]}")
        # C-contiguous and writable: the kernels' one specialization (a read-only array would compile another).
        z = np.require(z, requirements="CW")
        tau = np.require(tau, requirements="CW")
        if out is not None and not (type(out) is np.ndarray and out.dtype is _F8 and out.shape == z.shape
                                    and out.flags.c_contiguous and out.flags.writeable):
            _bad_out(out, z.shape)
        result = np.empty_like(z)  # a given out is left as it was if a row fails
        status = np.zeros(z.shape[0], dtype=np.int64)
        if self._extended:  # row by row on the extended model's compiled step
            entry = self._fast = self._fast or self._extended_entry()
            for row in range(z.shape[0]):
                status[row] = entry(z[row], tau[row], result[row])
        else:
            from sipfbm.engine import lockstep as _lockstep  # the batch in SIMD lanes: the numbers of k.forward_dynamics_batch (tested)

            _lockstep.derivative_lanes(z, tau, self._p, self.branch, result, status)
        bad = np.flatnonzero(status)
        if bad.size:
            row = int(bad[0])
            _raise_status(int(status[row]), z[row], tau[row], row)
        if out is None:
            return result
        out[...] = result
        return out

    def observables(self, z, *, strict: bool = True) -> Observables:
        """Full coordinates, energy, loop-closure residual and base position of states, in one pass.

        Parameters
        ----------
        z : array_like, shape (N, 8)
        strict : bool
            Raise on a row that cannot be assembled or whose rates or energy
            overflow (default), naming the first such row; if False, every
            entry of such a row is NaN instead (its per-state status), so a
            finite entry is always a real result.

        Returns
        -------
        Observables

        Raises
        ------
        StateError
            Wrong shape, non-finite entries, or (``strict``) a non-finite
            result from finite inputs: "non-finite result (the rates or the
            energy overflow) at z = ...", e.g. rates of 1e155 rad/s.
        UnreachableError, SingularityError
            (``strict``) The five-bar cannot assemble, or is singular.
        """
        z, single = _as_states(z)
        zz = np.require(np.atleast_2d(z), requirements="CW")  # one specialization, as _forward_batch
        n = zz.shape[0]
        rr = np.empty((n, 2 * S.N_RHO))
        energy = np.empty(n)
        closure = np.empty(n)
        base = np.empty((n, 2))
        status = np.zeros(n, dtype=np.int64)
        _k().observables_batch(zz, self._p, self.branch, rr, energy, closure, base, status)
        if self._extended:  # the rotors' kinetic energy (friction stores none)
            energy += 0.5 * (self._rotor_diagonal() * rr[:, S.N_RHO:] ** 2).sum(axis=1)
        bad = np.flatnonzero(status)
        if bad.size and strict:
            row = int(bad[0])
            _raise_status(int(status[row]), zz[row], None, None if single else row)
        return Observables(rr, energy, closure, base)

    def energy(self, z) -> np.ndarray | float:
        """Total mechanical energy K + U, J (U = 0 with the pendulum's centre of mass at the pivot height).

        Parameters
        ----------
        z : array_like, shape (8,) or (N, 8)

        Returns
        -------
        float or numpy.ndarray, shape (N,)
            Always finite.

        Raises
        ------
        StateError, UnreachableError, SingularityError
            As :meth:`observables` with ``strict``: in particular an energy
            that overflows (rates of 1e155 rad/s) is a StateError naming the state.
        """
        _, single = _as_states(z)
        e = self.observables(z).energy
        return float(e[0]) if single else e

    def full_coordinates(self, z) -> np.ndarray:
        """Full coordinates and rates ``[rho, rhod]`` from the state.

        Parameters
        ----------
        z : array_like, shape (8,) or (N, 8)

        Returns
        -------
        numpy.ndarray, shape (12,) or (N, 12)
            ``[q1, beta1, phi, theta, q2, beta2]`` (rad) followed by their rates
            (rad/s); the passive angles are on this model's ``branch``.
        """
        _, single = _as_states(z)
        rr = self.observables(z).rho_rhod
        return rr[0] if single else rr

    # ------------------------------------------------------- model matrices
    def full_matrices(self, z) -> FullMatrices:
        """The full-coordinate matrices of eq. (7) at a state.

        Parameters
        ----------
        z : array_like, shape (8,)
            State, see :mod:`sipfbm.core.state`.

        Returns
        -------
        FullMatrices

        Raises
        ------
        StateError
            As :meth:`observables`; also when a matrix overflows (the
            Coriolis matrix at huge rates): "non-finite result ...".
        """
        from sipfbm.model import numeric_generated as gen

        rr = self.full_coordinates(z)
        rho, rhod = rr[: S.N_RHO], rr[S.N_RHO :]
        p = self._p
        try:
            full = self._full_matrices(gen, rho, rhod, p)
        except OverflowError:  # ``x**k`` of Python floats raises where ``x*x`` gives inf
            full = None
        if full is None or not all(np.all(np.isfinite(m)) for m in full):
            raise StateError(_nonfinite_result(np.asarray(z, dtype=float), None, "", "the model matrices overflow"))
        if self._extended:  # the rotors turn with q1 and q2: their inertia on M's diagonal
            full = full._replace(M=full.M + np.diag(self._rotor_diagonal()))
        return full

    def _rotor_diagonal(self) -> np.ndarray:
        """The rotors' part of M at rho, its diagonal (6,), kg m^2 (constant; zero for Table 1's rig)."""
        from sipfbm.model import numeric_generated as gen

        return np.array(gen.extension_terms_s(*np.zeros(S.N_RHO), self.params.extensions())[S.N_RHO:])

    @staticmethod
    def _full_matrices(gen, rho, rhod, p) -> FullMatrices:
        return FullMatrices(
            M=evaluate(gen.mass_matrix, (6, 6), rho, p),
            C=evaluate(gen.coriolis_matrix, (6, 6), rho, rhod, p),
            g=evaluate(gen.gravity, (6,), rho, p),
            D=evaluate(gen.constraint_jacobian, (2, 6), rho, p),
            Ddot_rhod=evaluate(gen.constraint_bias, (2,), rho, rhod, p),
            R=evaluate(gen.projection, (6, 4), rho, p),
            Rdot=evaluate(gen.projection_rate, (6, 4), rho, rhod, p),
        )

    def reduced_matrices(self, z) -> ReducedMatrices:
        """Mbar, Cbar, gbar of the reduced model (13) at a state.

        Parameters
        ----------
        z : array_like, shape (8,)
            State, see :mod:`sipfbm.core.state`.

        Returns
        -------
        ReducedMatrices
        """
        f = self.full_matrices(z)
        Mbar = f.R.T @ f.M @ f.R
        Cbar = f.R.T @ f.C @ f.R + f.R.T @ f.M @ f.Rdot
        gbar = f.R.T @ f.g
        return ReducedMatrices(Mbar, Cbar, gbar)

    @staticmethod
    def input_matrix() -> np.ndarray:
        """``taubar = B_u tau``: the reduced generalized force of the two motor torques, shape (4, 2)."""
        Bu = np.zeros((S.N_Q, S.N_INPUT))
        for col, qi in enumerate(S.ACTUATED):
            Bu[qi, col] = 1.0
        return Bu

    def linearize(self, z_eq=None):
        """A, B of ``zd = A (z - z_eq) + B tau`` at an upright equilibrium (Sec. 4.2.1).

        See :func:`sipfbm.model.linearization.linearize`.

        Parameters
        ----------
        z_eq : array_like, shape (8,), optional
            The equilibrium; default the paper's.
        """
        from sipfbm.model.linearization import linearize

        return linearize(self, z_eq)


def check_start(model: SIPFBM, z0) -> np.ndarray:
    """``z0`` as a finite (8,) state at which the five-bar assembles.

    Parameters
    ----------
    model : SIPFBM
    z0 : array_like, shape (8,)

    Returns
    -------
    numpy.ndarray, shape (8,)

    Raises
    ------
    StateError
        Not a finite real (8,) state.
    UnreachableError, SingularityError
        The five-bar cannot assemble there, or is singular.
    """
    if np.iscomplexobj(z0):
        raise StateError("z0 must be a real state, got a complex array")
    try:
        z = np.array(z0, dtype=float)
    except (TypeError, ValueError, OverflowError):
        z = np.full(1, np.nan)
    if z.shape != (S.N_STATE,) or not np.all(np.isfinite(z)):
        raise StateError(f"z0 must be a finite state of shape (8,), got {np.array2string(np.asarray(z))[:200]}")
    model._check_assembly(z)  # raises UnreachableError / SingularityError on a bad start
    return z
