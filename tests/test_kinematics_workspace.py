import dataclasses

import numpy as np
import pytest

from kinematics import compute_workspace, forward, jit, largest_cube, measuring_points, reachable
from conftest import numpy_and_kernel


@pytest.fixture(scope="module")
def workspace(geometry):
    return compute_workspace(geometry, resolution=0.01)


def test_largest_cube_on_a_constructed_grid(rng):
    occ = rng.random((30, 30, 30)) < 0.3
    occ[4:11, 12:19, 20:27] = True  # a 7-cube
    s, start = largest_cube(occ)
    assert s == 7 and start.tolist() == [4, 12, 20]
    assert largest_cube(np.zeros((5, 5, 5), bool)) == (0, None)
    assert largest_cube(np.ones((4, 5, 6), bool))[0] == 4


def test_reachable_points_respect_every_limit(geometry, workspace):
    pose = forward(geometry, workspace.motors)  # strict: raises if a limit is broken
    assert np.max(np.abs(pose.tip - workspace.points)) <= 1e-12
    assert set(workspace.limits) >= {"motor_stroke", "leg_length", "joint_tilt", "singularity"}


def test_outside_points_are_rejected_for_a_named_reason(geometry, workspace):
    top = workspace.bbox_max + [0.0, 0.0, 0.02]
    ok, _, rejected = reachable(geometry, np.array([top, [0.0, 0.0, -0.12]]))
    assert not ok.any()
    assert rejected["motor_stroke"][1]


def test_volume_converges_within_its_uncertainty(geometry, workspace):
    fine = compute_workspace(geometry, resolution=0.005)
    assert abs(fine.volume - workspace.volume) <= workspace.volume_uncertainty
    assert fine.volume_uncertainty < workspace.volume_uncertainty
    assert 0.008 < fine.volume < 0.0098  # 8.9 litre (measured; see the issue note)


def test_the_design_cube_fits(geometry, workspace):
    assert workspace.cube_100mm_fits
    assert workspace.largest_cube_edge >= 0.1
    pts = measuring_points(geometry)
    assert pts.shape == (30, 3)
    assert reachable(geometry, pts)[0].all()


def test_boundary_mesh_encloses_the_voxel_volume(workspace):
    mesh = workspace.boundary_mesh()
    assert mesh.volume == pytest.approx(workspace.volume, rel=1e-9)


def test_bad_resolution_raises(geometry):
    with pytest.raises(ValueError, match="resolution"):
        compute_workspace(geometry, resolution=0.0)


# ---- the compiled flood fill and reachable() against their numpy references ---------------------
needs_numba = pytest.mark.skipif(not jit.available(), reason="numba is not installed")


@needs_numba
@pytest.mark.parametrize("tilt_limit", [True, False])
def test_workspace_kernel_equals_numpy(geometry, tilt_limit):
    g = geometry if tilt_limit else dataclasses.replace(geometry, joint_tilt_max=None)
    res = 0.01 if tilt_limit else 0.02
    calls = ([], [])
    with jit.policy("0"):
        ref = compute_workspace(g, resolution=res, progress=lambda *a: calls[0].append(a))
    with jit.policy("1"):
        fast = compute_workspace(g, resolution=res, progress=lambda *a: calls[1].append(a))
    assert fast.to_dict() == ref.to_dict()  # every figure, the rejected counts per limit too
    assert list(fast.rejected) == list(ref.rejected) and ("joint_tilt" in fast.rejected) == tilt_limit
    assert np.array_equal(fast.occupancy, ref.occupancy) and np.array_equal(fast.points, ref.points)
    assert np.max(np.abs(fast.motors - ref.motors)) <= 1e-12
    assert calls[0] == calls[1] and len(calls[0]) > 10  # the same waves


@needs_numba
def test_reachable_kernel_equals_numpy(geometry, rng):
    home = forward(geometry, np.zeros(3)).tip
    # around the workspace (every configuration within about the stroke), from home and from nearby starts
    tips = home + rng.uniform(-0.1, 0.1, size=(3000, 3))
    starts = [None, rng.uniform(-0.01, 0.01, size=(3000, 3))]
    for initial in starts:
        (ok0, z0, rej0), (ok1, z1, rej1) = numpy_and_kernel(reachable, geometry, tips, initial=initial)
        assert np.array_equal(ok0, ok1) and 0 < ok1.sum() < len(tips)
        assert list(rej0) == list(rej1)
        for name in rej0:
            assert np.array_equal(rej0[name], rej1[name]), name
        assert rej1["motor_stroke"].any() and rej1["leg_length"].any()
        assert np.array_equal(np.isnan(z0), np.isnan(z1))
        assert np.nanmax(np.abs(z1 - z0)) <= 1e-12
    # far outside (motors of metres, no solution, the singular surface): the same verdicts. The limits a
    # rejected point breaks may differ there: the numpy reference's law-of-cosines Newton runs until
    # every row of its batch converges, so its ill-conditioned rows depend on the batch around them
    wide = home + rng.uniform(-0.2, 0.2, size=(3000, 3))
    (ok0, _, rej0), (ok1, _, rej1) = numpy_and_kernel(reachable, geometry, wide)
    assert np.array_equal(ok0, ok1) and ok1.any()
    assert rej1["no_solution"].any() and rej1["singularity"].any() and rej1["joint_tilt"].any()
    # shapes: a batch of any shape, one point
    (ok0, z0, _), (ok1, z1, rej1) = numpy_and_kernel(reachable, geometry, tips[:24].reshape(2, 3, 4, 3))
    assert ok1.shape == (2, 3, 4) and z1.shape == (2, 3, 4, 3) and rej1["leg_length"].shape == (2, 3, 4)
    assert np.array_equal(ok0, ok1) and np.nanmax(np.abs(z1 - z0)) <= 1e-12
    with jit.policy("1"), pytest.raises(ValueError, match="tip"):
        reachable(geometry, np.array([[0.0, 0.0, np.nan]]))
