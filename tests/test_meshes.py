"""The machine's primitive meshes made in numpy (sim._meshes) against trimesh's, which they replace:
the MJCF assets byte for byte, the recording's shapes surface for surface."""

import subprocess
import sys

import numpy as np
import pytest

import kinematics as kin
from sim import _meshes
from sim.mjcf import BASE_THICK, BASE_WIDTH, CARRIAGE_SIZE, RAIL_MARGIN, RAIL_OFFSET, RAIL_SIZE, RUNNER_HALF, \
    RUNNER_WALL, meshes
from sim.validation.elastic import tubes_changed

trimesh = pytest.importorskip("trimesh")


def _trimesh_meshes(geometry):
    """sim.mjcf.meshes as it was written with trimesh (the reference)."""
    tube = geometry.physics.legs
    s0, s1 = tube.extent
    r_out = tube.outer_diameter / 2
    leg = trimesh.creation.annulus(r_min=r_out - tube.wall, r_max=r_out, height=s1 - s0, sections=24)
    leg.apply_translation([0, 0, (s0 + s1) / 2])
    runner = trimesh.creation.annulus(r_min=r_out + 0.001, r_max=r_out + 0.001 + RUNNER_WALL,
                                      height=2 * RUNNER_HALF, sections=24)
    lo, hi = geometry.motor_stroke
    rail = trimesh.creation.box((RAIL_SIZE[0], RAIL_SIZE[1], hi - lo + 2 * RAIL_MARGIN))
    radius = float(np.mean(np.linalg.norm(geometry.pivot_home[:, :2], axis=1)))
    r_in = radius + RAIL_OFFSET - BASE_WIDTH / 2
    base = trimesh.creation.annulus(r_min=r_in, r_max=r_in + BASE_WIDTH, height=BASE_THICK, sections=48)
    return {name: m.export(file_type="stl") for name, m in
            {"leg": leg, "runner": runner, "carriage": trimesh.creation.box(CARRIAGE_SIZE), "rail": rail,
             "base": base}.items()}


@pytest.mark.parametrize("delta", [{}, {"dwall": 2e-4}, {"dwall": -3e-4, "dE_rel": 0.1}])
def test_the_models_stl_assets_are_trimeshs_byte_for_byte(delta):
    """The nominal machine's assets and those of twins with other tubes (the elastic columns' machines,
    built from memory): the same STL bytes as trimesh's annuli, boxes and export."""
    g = kin.load_geometry()
    g = tubes_changed(g, delta) if delta else g
    assert meshes(g) == _trimesh_meshes(g)


@pytest.mark.parametrize("args", [(0.005, 0.006, 0.3, 24), (0.2, 0.26, 0.02, 48), (1.0, 3.0, 7.0, 5)])
def test_annulus_is_trimeshs(args):
    v, f = _meshes.annulus(*args)
    ref = trimesh.creation.annulus(r_min=args[0], r_max=args[1], height=args[2], sections=args[3])
    assert np.array_equal(v, ref.vertices) and np.array_equal(f, ref.faces) and f.dtype == np.int64
    assert _meshes.stl(v, f) == ref.export(file_type="stl")


def test_box_and_a_degenerate_triangle_in_stl():
    v, f, n = _meshes.box((0.01, 0.02, 0.3))
    ref = trimesh.creation.box((0.01, 0.02, 0.3))
    assert np.array_equal(v, ref.vertices) and np.array_equal(f, ref.faces)
    assert _meshes.stl(v, f, n) == ref.export(file_type="stl")
    # a zero-area triangle: normal 0, as trimesh pads it
    v2 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0.0]])
    f2 = np.array([[0, 1, 2], [0, 1, 3]])
    assert _meshes.stl(v2, f2) == trimesh.Trimesh(v2, f2, process=False).export(file_type="stl")


def _triangles(v, f):
    """Each triangle as the sorted tuple of its corners (rounded): the surface, whatever the numbering."""
    return sorted(tuple(sorted(map(tuple, np.round(v[t], 12)))) for t in f)


@pytest.mark.parametrize("mine, ref", [
    (lambda: _meshes.icosphere(2, 0.013), lambda: trimesh.creation.icosphere(subdivisions=2, radius=0.013)),
    (lambda: _meshes.icosphere(1, 2.5), lambda: trimesh.creation.icosphere(subdivisions=1, radius=2.5)),
    (lambda: _meshes.cylinder(0.01, 0.05, 24), lambda: trimesh.creation.cylinder(radius=0.01, height=0.05, sections=24)),
    (lambda: _meshes.cylinder(0.3, 0.02, 7), lambda: trimesh.creation.cylinder(radius=0.3, height=0.02, sections=7)),
])
def test_the_recordings_spheres_and_cylinders_are_trimeshs_surfaces(mine, ref):
    """The same vertices and triangles (to 1e-12 of the size), outward and closed."""
    v, f = mine()
    r = ref()
    scale = np.abs(r.vertices).max()
    assert v.shape == r.vertices.shape and f.shape == r.faces.shape and f.dtype == np.int64
    assert _triangles(v / scale, f) == _triangles(np.asarray(r.vertices) / scale, np.asarray(r.faces))
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    assert np.all(np.einsum("ij,ij->i", np.cross(b - a, c - a), (a + b + c) / 3) > 0)  # outward
    m = trimesh.Trimesh(v, f, process=False)
    assert m.is_watertight and m.is_winding_consistent and m.volume == pytest.approx(r.volume, rel=1e-12)


def test_machines_and_their_recording_need_no_trimesh():
    """A twin built from memory (other tubes: its meshes generated) and the recording's meshes of the
    machine import no trimesh (its import costs ~0.5 s)."""
    code = ("import sys; import kinematics as kin; from sim import VirtualMachine; from sim.rrd import body_meshes; "
            "from sim.validation.elastic import tubes_changed; "
            "vm = VirtualMachine(tubes_changed(kin.load_geometry(), {'dwall': 1e-4}), frame='elastic'); "
            "m = body_meshes(VirtualMachine(kin.load_geometry()).model); "
            "assert 'trimesh' not in sys.modules and len(m) > 5, sorted(m)")
    subprocess.run([sys.executable, "-c", code], check=True)
