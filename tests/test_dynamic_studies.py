"""sim.dynamic_studies.largest_below: the envelope's limit from errors measured at ascending
speeds or accelerations (log-log interpolation to the crossing)."""

import numpy as np
import pytest

from sim import largest_below


def test_a_power_law_crossing_is_found_exactly():
    xs = np.array([0.1, 1.0, 10.0, 100.0])
    errors = 3e-9 * xs ** 2  # a straight line in log-log: the interpolation is exact
    threshold = 3e-9 * 5.0 ** 2
    value, bound = largest_below(xs, errors, threshold)
    assert bound == "at" and value == pytest.approx(5.0, rel=1e-12)


def test_none_failing_and_the_first_failing():
    xs = [1.0, 2.0, 4.0]
    assert largest_below(xs, [1e-9, 2e-9, 3e-9], 1e-8) == (4.0, "above")
    assert largest_below(xs, [2e-8, 3e-8, 4e-8], 1e-8) == (1.0, "below")
    # a failure after a pass stops the limit there, even if a larger x passes again
    value, bound = largest_below(xs, [1e-9, 1e-7, 1e-9], 1e-8)
    assert bound == "at" and 1.0 < value < 2.0
