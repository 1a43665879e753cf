"""The tests of sipfbm.optimal need CasADi (the [optimal] extra, also in [test])."""

import pytest

pytest.importorskip("casadi")
