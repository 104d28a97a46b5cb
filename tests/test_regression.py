"""Regression: short runs of every experiment's flights give the numbers stored from the
version before the loop's records refactor (issue 12), to 1e-9 relative. This is not a physics
test (those are elsewhere); it guards refactors that must not change results. A change that is
meant to change results regenerates the numbers (tests/regression_runs.py) and says why.

Regenerated (only the runs that changed): issue 21, the actuator compensation's derivative taken
along the predicted actual motion in Omega^2 coordinates and the realistic stack's default
compensation (rotor_speed_feedback): the realistic and compensated runs; every ideal-stack run
still matched the numbers stored before, to 1e-9, and keeps them."""

import json

import numpy as np
import pytest

from regression_runs import DATA, runs


@pytest.fixture(scope="module")
def current():
    return runs()


def test_runs_reproduce_the_stored_numbers(current):
    stored = json.loads(DATA.read_text())
    assert set(current) == set(stored)
    for run, signals in stored.items():
        for name, values in signals.items():
            np.testing.assert_allclose(current[run][name], values, rtol=1e-9, atol=1e-12,
                                       err_msg=f"{run}: {name}")
