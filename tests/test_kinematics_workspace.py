import numpy as np
import pytest

from kinematics import compute_workspace, forward, largest_cube, measuring_points, reachable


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
