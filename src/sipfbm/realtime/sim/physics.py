"""The simulated rig's physics, without sockets or clocks: :class:`RigPhysics`.

The model, the torque held, the knocks and the encoders. It advances when
told (one tick per :meth:`RigPhysics.step`), so it is tested in process; the
rig's process (:mod:`sipfbm.realtime.sim.server`) advances it in real time.
The pendulum is held at its start state until the drives are first enabled
(as a rig is held by hand until its controller runs); from then on the physics
runs, and the rig's clock counts from that moment. It applies torque only while
enabled; "disable" zeroes the torque first.
"""

from __future__ import annotations

import math

import numpy as np

from sipfbm.core.stops import StopCode
from sipfbm.realtime.sim.config import RigConfig


class RigPhysics:
    """The simulated rig's physics, without sockets or clocks: it advances one tick per :meth:`step`.

    Holds the state (held at ``z0`` until the first :meth:`enable`), the torque
    last commanded while enabled (zero while disabled), the knocks' force for
    each tick (precomputed: tick ``i``, the time ``[i tick_s, (i + 1) tick_s)``,
    holds each knock's mean force over it by
    :func:`~sipfbm.scenario.disturbances.force_schedule`'s rule, so that it gets the
    knock's exact impulse; only a knock's first and last ticks can be partial),
    and the encoders (:meth:`angles`, quantized).

    Parameters
    ----------
    config : RigConfig
        Start, parameters, encoders, tick and knocks (the network settings are
        :class:`RigServer`'s).

    Raises
    ------
    SettingsError
        A knock that is not valid, or knocks at different arms.
    """

    def __init__(self, config: RigConfig) -> None:
        from sipfbm.engine import kernels
        from sipfbm.scenario.disturbances import Knock, edge_shares, knock_arm
        from sipfbm.model.dynamics import SIPFBM
        from sipfbm.core.params import Parameters

        params = Parameters.from_dict(config.params)
        model = SIPFBM(params)
        self._kernels = kernels
        self._p, self._branch = params.as_array(), model.branch
        # The model extensions (friction, rotors, actuator lag): sipfbm.engine.simloop.advance_ext, the lag's state in
        # self._applied; Table 1's rig keeps the kernel it always had.
        self.extended = params.extended
        self._x = np.array(params.extensions())
        self._applied = np.zeros(2)
        self.tick_s = float(config.tick_s)
        self._z = np.asarray(config.z0, dtype=float).reshape(1, 8).copy()
        self._tau = np.zeros((1, 2))
        self._out = np.empty((1, 8))
        self._status = np.zeros(1, dtype=np.int64)
        self._work = kernels.new_work()
        self.knocks = tuple(Knock.from_dict(k) for k in config.knocks)
        self.arm = knock_arm(self.knocks, params.lcp)
        # (first tick, last tick, share of the first, share of the last, Fx, Fy) per knock
        self._knock_ticks = [(*edge_shares(k, self.tick_s), k.force[0], k.force[1]) for k in self.knocks]
        self._F_zero, self._F = np.zeros((1, 3)), np.zeros((1, 3))
        counts = config.counts_per_rev
        self._steps = 2 * math.pi / np.asarray(counts, dtype=float) if counts else None
        self.enabled = False
        self.started = False  # the pendulum is held at z0 until the drives are first enabled
        self.tick = 0  # ticks simulated since then
        self.status = "ok"
        self._advance(self._F_zero, commit=False)  # compile (or load) before the first request

    @property
    def z(self) -> np.ndarray:
        """The true state, shape (8,), in the order of :mod:`sipfbm.core.state` (a copy)."""
        return self._z[0].copy()

    @property
    def tau(self) -> np.ndarray:
        """The torque held, [tau1, tau2], N m (a copy; zero while disabled)."""
        return self._tau[0].copy()

    @property
    def t(self) -> float:
        """The rig's time, s since the first enable (``tick x tick_s``)."""
        return self.tick * self.tick_s

    def enable(self) -> bool:
        """Enable the drives; the first enable releases the pendulum and starts the rig's clock.

        Returns
        -------
        bool
            True if this enable started the physics (the first one).
        """
        first = not self.started
        self.enabled = self.started = True
        return first

    def disable(self) -> None:
        """Zero the torque, then disable the drives (a disabled drive applies no torque: no lag)."""
        self._tau[:] = 0.0
        self._applied[:] = 0.0
        self.enabled = False

    def command(self, tau1: float, tau2: float) -> bool:
        """Hold the torques [tau1, tau2], N m, if the drives are enabled; ignore them if not.

        Parameters
        ----------
        tau1 : float
            Torque on the joint of q1, N m.
        tau2 : float
            Torque on the joint of q2, N m.

        Returns
        -------
        bool
            True if applied, False if ignored (drives disabled).
        """
        if not self.enabled:
            return False
        self._tau[0, 0], self._tau[0, 1] = tau1, tau2
        return True

    def set_tilt(self, phi: float, theta: float) -> None:
        """Fault injection: set the pendulum's tilt.

        Parameters
        ----------
        phi : float
            The tilt phi, rad.
        theta : float
            The tilt theta, rad.
        """
        self._z[0, 1], self._z[0, 2] = phi, theta

    def force(self, tick: int) -> np.ndarray:
        """The knocks' force held over tick ``tick``, (1, 3): (Fx, Fy, 0) in Sigma_0, N.

        Parameters
        ----------
        tick : int
            Tick index; tick ``i`` is ``[i tick_s, (i + 1) tick_s)`` on the rig's clock.
        """
        F = self._F_zero
        for first, last, share_first, share_last, fx, fy in self._knock_ticks:
            if first <= tick <= last:
                share = share_first if tick == first else share_last if tick == last else 1.0
                if F is self._F_zero:
                    F = self._F
                    F[0, 0] = F[0, 1] = 0.0
                F[0, 0] += share * fx
                F[0, 1] += share * fy
        return F

    def step(self) -> None:
        """Advance one tick with the torque and the tick's knock force held (nothing before the first enable).

        A failure of the model (e.g. the five-bar out of its workspace, or a
        state that became non-finite) freezes the state and is reported in
        :attr:`status` (``"ok"`` until then), named by its
        :class:`~sipfbm.core.stops.StopCode`.
        """
        if not self.started:
            return
        if self.status == "ok":
            self._advance(self.force(self.tick))
            if self._status[0]:
                code = int(self._status[0])
                self.status = f"its model failed: {StopCode(code).message(self.t)} (kernel status {code})"
            else:
                self._z[:] = self._out
        self.tick += 1

    @property
    def applied(self) -> np.ndarray:
        """The torque the drives apply, [tau1, tau2], N m (a copy): :attr:`tau` after the actuator lag."""
        return (self._applied if self.extended else self._tau[0]).copy()

    def _advance(self, F: np.ndarray, commit: bool = True) -> None:
        """One RK4 tick into ``self._out`` and ``self._status`` (the extended model's with its lag, if any)."""
        if not self.extended:
            self._kernels.dynamics_rows(self._z, self._tau, F, self.arm, self._p, self._branch, self.tick_s, 1,
                                        self._out, self._status, self._work)
            return
        from sipfbm.engine.simloop import advance_ext

        a = self._applied if commit else self._applied.copy()
        self._status[0] = advance_ext(self._z[0], self._tau[0], a, F[0], self.arm, self._p, self._x,
                                      self._branch, self.tick_s, 1, self._out[0])

    def angles(self) -> tuple[float, float, float, float]:
        """What the encoders read: q1, phi, theta, q2, rad, quantized to the counts per revolution."""
        a = self._z[0, :4]
        if self._steps is not None:
            a = self._steps * np.round(a / self._steps)
        return tuple(float(v) for v in a)
