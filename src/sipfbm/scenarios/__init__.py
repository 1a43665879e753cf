"""The scenarios shipped with sipfbm, as TOML files (data only, no code).

``paper-simulation``, ``paper-experiment`` and ``free-fall``; :func:`sipfbm.scenario.load`
reads one by name, :func:`sipfbm.scenario.shipped` lists them, and the module docstring of
:mod:`sipfbm.scenario` describes their keys.
"""
