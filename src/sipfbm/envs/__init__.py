"""Gymnasium environments of the SIP+FBM (needs the ``[rl]`` extra: ``pip install 'sipfbm[rl]'``).

Importing this package registers ``sipfbm/Balance-v0`` (:class:`BalanceEnv`), its
native vectorised form (``gymnasium.make_vec("sipfbm/Balance-v0",
vectorization_mode="vector_entry_point")``, :class:`BalanceVectorEnv`) and
``sipfbm/Track-v0`` (:class:`TrackEnv`, the base along a reference path).
Importing :mod:`sipfbm` itself never imports Gymnasium.
"""

from __future__ import annotations

from sipfbm.core.extras import require

# Without Gymnasium: a MissingExtraError (an ImportError) saying ``pip install 'sipfbm[rl]'``.
gymnasium = require("gymnasium", extra="rl", purpose="sipfbm.envs (the Gymnasium environments)", dist="Gymnasium")

from sipfbm.envs.balance import BalanceEnv
from sipfbm.envs.config import EnvConfig
from sipfbm.envs.track import TrackEnv
from sipfbm.envs.vector import BalanceVectorEnv

__all__ = ["BalanceEnv", "BalanceVectorEnv", "EnvConfig", "TrackEnv"]

if "sipfbm/Balance-v0" not in gymnasium.registry:
    gymnasium.register(id="sipfbm/Balance-v0", entry_point="sipfbm.envs.balance:BalanceEnv",
                       vector_entry_point="sipfbm.envs.vector:BalanceVectorEnv")
if "sipfbm/Track-v0" not in gymnasium.registry:
    gymnasium.register(id="sipfbm/Track-v0", entry_point="sipfbm.envs.track:TrackEnv")
