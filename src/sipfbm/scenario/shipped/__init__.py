"""The scenarios shipped with sipfbm, as TOML files (data only, no code).

``paper-simulation``, ``paper-experiment``, ``free-fall`` and the tracking runs ``track-circle``,
``track-figure-eight`` and ``track-move``; :func:`sipfbm.scenario.spec.load`
reads one by name, :func:`sipfbm.scenario.spec.shipped` lists them, and the module docstring of
:mod:`sipfbm.scenario.spec` describes their keys.
"""
