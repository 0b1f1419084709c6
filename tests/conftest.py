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


def kernel_block_stats(dev, ok, p, am_cov):
    """The compiled MC statistics (errors._kernels_mc.block_stats) of deviations ``dev`` (m, n, 3)
    and flags ``ok`` (m, n) at level ``p`` (AM covariances ``am_cov`` or None): its outputs
    (n_ok, mean, cov, m4, low, high, k^2, inside), as errors.montecarlo._block calls it."""
    from errors import montecarlo as mcm
    from kinematics import jit

    m, n = ok.shape
    kern = jit.kernels("errors._kernels_mc")
    par, am, has_am = mcm._kernel_parameters(p, am_cov, n)
    out = (np.empty(n, np.int64), np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3)),
           np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n))
    kern.block_stats(np.ascontiguousarray(dev.transpose(1, 2, 0)), np.ascontiguousarray(ok.T), par,
                     am, has_am, mcm._workspace(kern, m)[0], *out)
    return out
