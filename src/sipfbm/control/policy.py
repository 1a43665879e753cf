"""A learned policy as a controller: the same policy in ``simulate``, ``run`` and the benchmark.

A policy trained on :mod:`sipfbm.envs` maps an observation (the measured state,
float32, clipped to the observation bounds) to an action in [-1, 1] (torques
divided by the torque limit). :class:`PolicyController` undoes that scaling
around any policy object::

    controller = PolicyController(policy, torque_limit=1.0)   # or .from_env(policy, env)
    controller.reset()
    tau = controller(t, y)        # y (8,) measured state; tau (2,) N m

A policy trained on ``sipfbm/Track-v0`` observes 12 numbers: the measured state, then
the reference's position and velocity at the time of the observation. Given the
``reference`` (or built ``from_env`` on a tracking env), the controller appends
``reference.evaluate(t)``'s position and velocity to ``y`` as that env does.

The policy is either an object with ``predict(obs, deterministic=True) -> (action, state)``
(Stable-Baselines3's models and policies) or a plain callable ``obs -> action``.
:class:`MLPPolicy` is such an object in NumPy alone: a multilayer perceptron read
from an ``.npz`` file (:func:`save_mlp` writes one), so that a policy trained with
torch runs where torch is not installed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError, StateError
from sipfbm.control.controllers import BaseController, check_measurement

#: Activations an :class:`MLPPolicy` knows (between hidden layers; the last layer is linear).
ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0), "identity": lambda x: x}
#: Format version written by :func:`save_mlp`.
MLP_FORMAT = 1
#: Numbers of a tracking observation after the measured state: the reference's position (m) and velocity (m/s).
N_REFERENCE = 4
#: Observation sizes a policy may take: the measured state, or the state and the reference (``sipfbm/Track-v0``).
OBSERVATION_SIZES = (S.N_STATE, S.N_STATE + N_REFERENCE)

#: Largest policy file, and its arrays once unpacked, bytes (the shipped one is 19 kB).
MAX_POLICY_BYTES = 64 << 20


def _bounds(value: Any, name: str, default: float, n: int = S.N_STATE) -> np.ndarray:
    """An observation bound: None (``default`` everywhere) or ``n`` numbers (inf allowed)."""
    if value is None:
        return np.full(n, default)
    arr = np.asarray(value, dtype=float) if np.ndim(value) == 1 else np.empty(0)
    if arr.shape != (n,) or np.any(np.isnan(arr)):
        raise SettingsError(f"{name} must be {n} numbers (the observation's bounds), got {value!r}", (name,))
    return arr


def _reference(reference: Any) -> Any:
    """``reference`` if it is None or a :class:`sipfbm.tracking.references.Reference`, else a SettingsError."""
    if reference is not None:
        from sipfbm.tracking.references import Reference

        if not isinstance(reference, Reference):
            raise SettingsError(f"reference must be a sipfbm.tracking.references.Reference or None, got {reference!r}",
                                ("reference",))
    return reference


class PolicyController(BaseController):
    """A policy on scaled observations and actions as a sipfbm controller ``tau = torque_limit * a``.

    Each call clips the measurement ``y`` to ``[obs_low, obs_high]``, casts it to
    ``dtype`` (the environments observe float32), asks the policy for an action,
    clips it to [-1, 1] (as the environments do) and returns ``torque_limit * a``.
    With a ``period``, a new action is asked only every ``period`` s and held in
    between (the policy's control period, whatever the loop's rate).

    Parameters
    ----------
    policy : object
        ``policy.predict(obs, deterministic=True) -> (action, state)`` or a callable ``obs -> action``.
    torque_limit : float
        N m per unit of action (the environment's ``torque_limit``).
    obs_low, obs_high : array_like, shape (8,) or (12,), optional
        Observation bounds (default: none); 12 numbers with a ``reference``.
    period : float, optional
        Hold time of an action, s (None: a new action at every call).
    dtype : numpy dtype
        Of the observation given to the policy (float32 as in the environments; float64 for a
        policy that wants the exact measurement).
    deterministic : bool
        Passed to ``predict``.
    reference : sipfbm.tracking.references.Reference, optional
        For a policy of ``sipfbm/Track-v0``: the observation is ``y`` then the reference's
        position (m) and velocity (m/s) at the call's time ``t`` (12 numbers).

    Raises
    ------
    SettingsError
        A policy that is neither, bad limits, bounds, period or reference, or an
        :class:`MLPPolicy` whose input size is not the observation's.
    """

    def __init__(self, policy: Any, *, torque_limit: float, obs_low=None, obs_high=None,
                 period: float | None = None, dtype=np.float32, deterministic: bool = True,
                 reference: Any = None) -> None:
        if not (callable(getattr(policy, "predict", None)) or callable(policy)):
            raise SettingsError(f"policy must have predict(obs, deterministic=...) or be callable, got {policy!r}",
                                ("policy",))
        if not (isinstance(torque_limit, (int, float)) and math.isfinite(torque_limit) and torque_limit > 0):
            raise SettingsError(f"torque_limit must be a positive number of N m, got {torque_limit!r}",
                                ("torque_limit",))
        if period is not None and not (isinstance(period, (int, float)) and 0 < period < math.inf):
            raise SettingsError(f"period must be a positive time in s or None, got {period!r}", ("period",))
        self.policy, self.torque_limit, self.period = policy, float(torque_limit), period
        self.reference = _reference(reference)
        n = S.N_STATE + (N_REFERENCE if reference is not None else 0)
        inputs = getattr(policy, "n_inputs", n) if isinstance(policy, MLPPolicy) else n
        if inputs != n:
            raise SettingsError(f"the policy takes {inputs} numbers but the observation has {n} "
                                + ("(pass reference= for a tracking policy)" if inputs > n else
                                   "(a balance policy takes no reference)"), ("policy", "reference"))
        self.obs_low, self.obs_high = _bounds(obs_low, "obs_low", -np.inf, n), _bounds(obs_high, "obs_high", np.inf, n)
        if np.any(self.obs_low > self.obs_high):
            raise SettingsError("obs_low must not exceed obs_high", ("obs_low", "obs_high"))
        self.dtype, self.deterministic = np.dtype(dtype), bool(deterministic)
        self._next: float | None = None
        self._tau = np.zeros(S.N_INPUT)

    @classmethod
    def from_env(cls, policy: Any, env: Any, **kwargs: Any) -> "PolicyController":
        """The controller with the scaling of a :mod:`sipfbm.envs` environment (single or vector).

        Parameters
        ----------
        policy : object
            As in the class.
        env : gymnasium.Env or gymnasium.vector.VectorEnv
            A ``sipfbm/Balance-v0`` environment (wrapped or not) or its native vector form.
        **kwargs : dict
            Override ``period`` (default the env's control period), ``dtype``, ``deterministic``.

        Raises
        ------
        SettingsError
            An environment without a sipfbm config, or one whose observation is neither the 8
            measured numbers nor a tracking env's 12 (state and reference).
        """
        base = getattr(env, "unwrapped", env)
        config = getattr(base, "config", None)
        space = getattr(env, "single_observation_space", None) or getattr(env, "observation_space", None)
        if config is None or not hasattr(config, "observation_bounds"):
            raise SettingsError(f"env must be a sipfbm.envs environment, got {env!r}", ("env",))
        shape = getattr(space, "shape", None)
        tracking = shape == (OBSERVATION_SIZES[1],) and getattr(base, "reference", None) is not None
        if shape != (S.N_STATE,) and not tracking:
            raise SettingsError(f"the policy controller takes the 8 measured numbers, or 12 of a tracking env with "
                                f"its reference; this env observes {shape}", ("env",))
        low, high = (space.low, space.high) if tracking else config.observation_bounds()
        kwargs.setdefault("period", config.control_dt)
        if tracking:
            kwargs.setdefault("reference", base.reference)
        return cls(policy, torque_limit=config.torque_limit, obs_low=low, obs_high=high, **kwargs)

    @classmethod
    def from_file(cls, path: str | Path, **kwargs: Any) -> "PolicyController":
        """The controller of an ``.npz`` policy of :func:`save_mlp` (its scaling and period included).

        Parameters
        ----------
        path : str or Path
        **kwargs : dict
            Override ``period``, ``dtype``, ``deterministic``; ``reference`` for a tracking policy.
        """
        policy = MLPPolicy.load(path)
        kwargs.setdefault("period", policy.meta.get("period"))
        return cls(policy, torque_limit=policy.meta["torque_limit"], obs_low=policy.meta.get("obs_low"),
                   obs_high=policy.meta.get("obs_high"), **kwargs)

    def reset(self) -> None:
        """Forget the held action (and reset the policy if it has a ``reset``)."""
        self._next, self._tau = None, np.zeros(S.N_INPUT)
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()

    def action(self, y: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The policy's action for the measurement ``y`` (8,), clipped to [-1, 1], shape (2,).

        Parameters
        ----------
        y : numpy.ndarray, shape (8,)
            The measured state (:mod:`sipfbm.core.state`'s order), rad and rad/s.
        t : float
            Time of the measurement, s (read only with a ``reference``: the reference at ``t`` is observed).

        Returns
        -------
        numpy.ndarray, shape (2,)

        Raises
        ------
        StateError
            A measurement that is not 8 finite numbers, or an action that is not 2 finite numbers.
        """
        y = check_measurement(y)
        if self.reference is not None:
            r = self.reference.evaluate(float(t))
            y = np.concatenate([y, r.position, r.velocity])
        obs = np.clip(y, self.obs_low, self.obs_high).astype(self.dtype)
        if callable(getattr(self.policy, "predict", None)):
            out = self.policy.predict(obs, deterministic=self.deterministic)
            a = out[0] if isinstance(out, tuple) else out
        else:
            a = self.policy(obs)
        return np.clip(_as_action(a, self.policy), -1.0, 1.0)

    def law(self, t: float, y: np.ndarray) -> np.ndarray:
        """The policy's torque, ``torque_limit`` times its action, held for ``period`` s, N m, (2,).

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray, shape (8,)
            Measured state (checked by the base's ``__call__``).
        """
        if self.period is None or self._next is None or t >= self._next - 1e-9:
            self._tau = self.torque_limit * self.action(y, t)
            self._next = t + self.period if self.period is not None else None
        return self._tau.copy()

    def __repr__(self) -> str:
        ref = "" if self.reference is None else f", reference={self.reference!r}"
        return f"PolicyController({self.policy!r}, torque_limit={self.torque_limit:g}, period={self.period!r}{ref})"


def _as_action(a: Any, policy: Any) -> np.ndarray:
    """A policy's output as 2 finite floats (shape (2,) or (1, 2)), else a StateError naming the policy."""
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        arr = np.empty(0)
    arr = arr.reshape(-1) if arr.shape in ((S.N_INPUT,), (1, S.N_INPUT)) else np.empty(0)
    if arr.shape != (S.N_INPUT,) or not np.all(np.isfinite(arr)):
        text = repr(a)
        raise StateError(f"policy {policy!r} returned {text[:80]} for an observation; expected 2 finite numbers "
                         "(tau1, tau2 scaled to [-1, 1])")
    return arr


class MLPPolicy:
    """A multilayer perceptron in NumPy: ``a = W_n f(W_(n-1) f(...(W_1 x + b_1))) + b_n`` on a normalized input.

    ``x = clip((obs - obs_mean) * obs_scale, -obs_clip, obs_clip)`` (Stable-Baselines3's
    ``VecNormalize``); ``f`` the activation between layers; the last layer is linear (the
    deterministic action of a Gaussian policy is its mean).

    Parameters
    ----------
    weights : sequence of (W, b)
        Layer ``i`` maps ``W.shape[1]`` inputs to ``W.shape[0]`` outputs; the first takes 8 (a balance
        policy) or 12 (a tracking policy: state and reference), the last gives 2.
    activation : {"tanh", "relu", "identity"}
    obs_mean, obs_scale : array_like, shape (n_inputs,), optional
        Input normalization (default 0 and 1).
    obs_clip : float, optional
        Clip of the normalized input (default none).
    meta : dict, optional
        What the controller needs: ``torque_limit``, ``obs_low``, ``obs_high``, ``period``.
    """

    def __init__(self, weights: Sequence[tuple[Any, Any]], activation: str = "tanh", obs_mean=None,
                 obs_scale=None, obs_clip: float | None = None, meta: dict | None = None) -> None:
        if activation not in ACTIVATIONS:
            raise SettingsError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}",
                                ("activation",))
        self.layers = _check_layers(weights)
        self.activation = activation
        n = self.n_inputs
        self.obs_mean = _bounds(obs_mean, "obs_mean", 0.0, n)
        self.obs_scale = _bounds(obs_scale, "obs_scale", 1.0, n)
        if not (np.all(np.isfinite(self.obs_mean)) and np.all(np.isfinite(self.obs_scale))):
            raise SettingsError("obs_mean and obs_scale must be finite", ("obs_mean", "obs_scale"))
        self.obs_clip = math.inf if obs_clip is None else float(obs_clip)
        self.meta = dict(meta or {})

    @property
    def n_inputs(self) -> int:
        """Numbers of an observation: 8, or 12 for a tracking policy."""
        return int(self.layers[0][0].shape[1])

    def __call__(self, obs) -> np.ndarray:
        """The action (2,) for one observation (n_inputs,), or actions (N, 2) for observations (N, n_inputs)."""
        x = np.clip((np.asarray(obs, dtype=float) - self.obs_mean) * self.obs_scale, -self.obs_clip, self.obs_clip)
        f = ACTIVATIONS[self.activation]
        for i, (W, b) in enumerate(self.layers):
            x = x @ W.T + b
            if i < len(self.layers) - 1:
                x = f(x)
        return x

    def predict(self, obs, deterministic: bool = True):
        """Stable-Baselines3's form: ``(action, None)``; the action is deterministic whatever is asked.

        Parameters
        ----------
        obs : array_like, shape (n_inputs,) or (N, n_inputs)
            Observations.
        deterministic : bool
            Ignored (the MLP is the mean action).

        Returns
        -------
        tuple
            ``(action, None)``, the action of shape (2,) or (N, 2).
        """
        return self(obs), None

    @classmethod
    def load(cls, path: str | Path) -> "MLPPolicy":
        """The policy of an ``.npz`` file written by :func:`save_mlp`.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        MLPPolicy
            With ``meta`` holding the controller's ``torque_limit``, ``obs_low``, ``obs_high``, ``period``.

        Raises
        ------
        SettingsError
            A missing file, or one that is not such a policy (naming what is wrong).
        """
        from sipfbm.core.files import npz_arrays, read_bytes

        def refused(why: str) -> SettingsError:
            return SettingsError(f"cannot read the policy file {str(path)!r}: {why}", ("policy",))

        raw = read_bytes(path, MAX_POLICY_BYTES, lambda m: SettingsError(m, ("policy",)), "policy file")
        d = npz_arrays(raw, MAX_POLICY_BYTES, refused)
        if int(d.get("format", -1)) != MLP_FORMAT or "layers" not in d:
            raise SettingsError(f"{str(path)!r} is not a sipfbm MLP policy (format {MLP_FORMAT})", ("policy",))
        n = int(d["layers"])
        try:
            weights = [(d[f"W{i}"], d[f"b{i}"]) for i in range(n)]
        except KeyError as exc:
            raise SettingsError(f"{str(path)!r} lacks layer {exc}", ("policy",)) from exc
        meta = {"torque_limit": float(d["torque_limit"])}
        for key in ("obs_low", "obs_high"):
            if key in d:
                meta[key] = d[key]
        if "period" in d and float(d["period"]) > 0:
            meta["period"] = float(d["period"])
        clip = float(d["obs_clip"]) if "obs_clip" in d else None
        return cls(weights, str(d["activation"]), d.get("obs_mean"), d.get("obs_scale"), clip, meta)

    def __repr__(self) -> str:
        sizes = [self.layers[0][0].shape[1]] + [W.shape[0] for W, _ in self.layers]
        return f"MLPPolicy({'-'.join(map(str, sizes))}, {self.activation})"


def _check_layers(weights) -> list[tuple[np.ndarray, np.ndarray]]:
    """The layers as float arrays, chained from 8 (or 12) inputs to 2 outputs, finite."""
    layers, width = [], S.N_STATE
    for i, (W, b) in enumerate(weights):
        W, b = np.asarray(W, dtype=float), np.asarray(b, dtype=float)
        if i == 0 and W.ndim == 2 and W.shape[1] in OBSERVATION_SIZES:
            width = W.shape[1]
        if W.ndim != 2 or W.shape[1] != width or b.shape != (W.shape[0],):
            want = " or ".join(map(str, OBSERVATION_SIZES)) if i == 0 else width
            raise SettingsError(f"layer {i}: W must be (out, {want}) and b (out,), got {W.shape} and {b.shape}",
                                ("weights",))
        if not (np.all(np.isfinite(W)) and np.all(np.isfinite(b))):
            raise SettingsError(f"layer {i} has non-finite weights", ("weights",))
        layers.append((W, b))
        width = W.shape[0]
    if not layers or width != S.N_INPUT:
        raise SettingsError(f"the last layer must give {S.N_INPUT} actions, got {width}", ("weights",))
    return layers


def save_mlp(path: str | Path, weights: Sequence[tuple[Any, Any]], *, activation: str, torque_limit: float,
             obs_mean=None, obs_scale=None, obs_clip: float | None = None, obs_low=None, obs_high=None,
             period: float | None = None) -> str:
    """Write an :class:`MLPPolicy` and its controller's scaling to ``path`` (``.npz``, atomically).

    Parameters
    ----------
    path : str or Path
    weights, activation, obs_mean, obs_scale, obs_clip :
        As :class:`MLPPolicy`.
    torque_limit : float
        N m per unit of action.
    obs_low, obs_high : array_like, shape (n_inputs,), optional
        The observation bounds of the training environment.
    period : float, optional
        The training environment's control period, s.

    Returns
    -------
    str
        The path written.
    """
    from sipfbm.core.outputs import Staged

    mlp = MLPPolicy(weights, activation, obs_mean, obs_scale, obs_clip)  # validates
    data: dict[str, Any] = {"format": MLP_FORMAT, "layers": len(mlp.layers), "activation": activation,
                            "torque_limit": float(torque_limit), "obs_mean": mlp.obs_mean, "obs_scale": mlp.obs_scale}
    for i, (W, b) in enumerate(mlp.layers):
        data[f"W{i}"], data[f"b{i}"] = W.astype(np.float32), b.astype(np.float32)
    if obs_clip is not None:
        data["obs_clip"] = float(obs_clip)
    for key, value in (("obs_low", obs_low), ("obs_high", obs_high)):
        if value is not None:
            data[key] = _bounds(value, key, 0.0, mlp.n_inputs)
    if period is not None:
        data["period"] = float(period)
    path = Path(path)
    with Staged(path.parent) as staged:
        staged.write(path.name, lambda fh: np.savez_compressed(fh, **data), binary=True)
        staged.commit()
    return str(path)


#: Policies shipped with the package (``sipfbm/policies/``, provenance in the ``.json`` beside each).
SHIPPED = {"ppo_balance": "ppo_balance.npz"}


def shipped_policy(name: str = "ppo_balance", **kwargs: Any) -> PolicyController:
    """A shipped policy as a controller (NumPy only, no torch).

    ``ppo_balance``: PPO trained by ``examples/ppo_balance.py`` on ``sipfbm/Balance-v0`` (starts
    tilted up to 10 deg, 10 ms control period, 1 N m per unit of action, the nominal rig); it
    holds each action 10 ms. Its training and measured success rates are in
    ``sipfbm/policies/ppo_balance.json``.

    Parameters
    ----------
    name : str
        A key of :data:`SHIPPED`.
    **kwargs : dict
        As :meth:`PolicyController.from_file`.

    Returns
    -------
    PolicyController

    Raises
    ------
    SettingsError
        An unknown name.
    """
    if name not in SHIPPED:
        raise SettingsError(f"no shipped policy {name!r}; known: {', '.join(SHIPPED)}", ("policy",))
    return PolicyController.from_file(Path(__file__).resolve().parents[1] / "policies" / SHIPPED[name], **kwargs)


def ppo_balance(params: Any = None, dt: float | None = None) -> PolicyController:
    """The shipped PPO policy as a benchmark factory ``factory(params, dt)`` (``sipfbm.control.policy:ppo_balance``).

    Parameters
    ----------
    params : Parameters, optional
        Unused: the policy was trained on the nominal rig (Table 1).
    dt : float, optional
        Unused: the policy holds its action for its own 10 ms period at any sampling period.

    Returns
    -------
    PolicyController
    """
    return shipped_policy("ppo_balance")
