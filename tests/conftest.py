import numpy as np
import pytest

from kinematics import load_geometry


@pytest.fixture(scope="session")
def geometry():
    return load_geometry()


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def random_motors(geometry, rng, n, max_tilt_deg=29.0):
    """n random motor configurations across the workspace (all limits respected)."""
    from kinematics import random_configurations

    return random_configurations(geometry, rng, n, max_tilt=np.radians(max_tilt_deg))


def numpy_and_kernel(fn, *args, **kw):
    """``fn(*args, **kw)`` on the numpy reference path and on the compiled kernels
    (``kinematics.jit.policy`` "0" then "1"): (reference, fast)."""
    from kinematics import jit

    with jit.policy("0"):
        ref = fn(*args, **kw)
    with jit.policy("1"):
        fast = fn(*args, **kw)
    return ref, fast
