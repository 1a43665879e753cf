"""The scenarios shipped with sipfbm, as TOML files (data only, no code).

``paper-simulation``, ``paper-experiment``, ``free-fall`` and the tracking runs ``track-circle``,
``track-figure-eight`` and ``track-move``; :func:`sipfbm.scenario.load`
reads one by name, :func:`sipfbm.scenario.shipped` lists them, and the module docstring of
:mod:`sipfbm.scenario` describes their keys.
"""
