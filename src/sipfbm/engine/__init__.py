"""The compiled engine (numba): one RK4 step, the sampled loop, SIMD lanes, events, the sensor sample.

Internal to sipfbm: its names may change between releases.
"""
