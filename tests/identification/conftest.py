"""Logs shared by the identification tests (they take about a minute to simulate)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def truth_encoder_logs():
    """Six 80 s excited encoder logs of the rig with friction and rotors (test_identify_truth's recipe)."""
    from sipfbm.scenario import spec as scenario

    from .test_identify_truth import SECONDS, SEEDS, TRUTH, _logs

    return _logs(TRUTH, SECONDS, sensors=scenario.load("paper-experiment").sensors, seeds=SEEDS)
