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
    from kinematics import forward, limit_violations

    out = []
    while sum(len(o) for o in out) < n:
        z = rng.uniform(*geometry.motor_stroke, size=(4 * n, 3))
        pose = forward(geometry, z, strict=False, check_limits=False)
        bad = np.any(np.stack(list(limit_violations(geometry, pose).values())), axis=0)
        bad |= pose.tilt.max(-1) > np.radians(max_tilt_deg)
        out.append(z[~bad])
    return np.concatenate(out)[:n]
