"""The recording's primitive meshes (sim.rrd), made in numpy, against trimesh's."""

import numpy as np
import pytest

from sim.rrd import _box, _cylinder, _icosphere

trimesh = pytest.importorskip("trimesh")


def _triangles(v, f, decimals=12):
    """Each triangle as the sorted tuple of its corners (rounded): the surface, whatever the numbering."""
    return sorted(tuple(sorted(map(tuple, np.round(v[t], decimals)))) for t in f)


def _outward(v, f):
    """Every triangle's normal points away from the (convex) shape's centre."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    return bool(np.all(np.einsum("ij,ij->i", n, (a + b + c) / 3 - v.mean(0)) > 0))


@pytest.mark.parametrize("shape, mine, ref", [
    ("sphere", lambda: _icosphere(2, 0.013), lambda: trimesh.creation.icosphere(subdivisions=2, radius=0.013)),
    ("sphere 1", lambda: _icosphere(1, 2.5), lambda: trimesh.creation.icosphere(subdivisions=1, radius=2.5)),
    ("cylinder", lambda: _cylinder(0.01, 0.05, 24), lambda: trimesh.creation.cylinder(radius=0.01, height=0.05,
                                                                                      sections=24)),
    ("cylinder 7", lambda: _cylinder(0.3, 0.02, 7), lambda: trimesh.creation.cylinder(radius=0.3, height=0.02,
                                                                                      sections=7)),
    ("box", lambda: _box([0.01, 0.02, 0.03]), lambda: trimesh.creation.box([0.01, 0.02, 0.03])),
])
def test_primitives_are_trimeshs(shape, mine, ref):
    """The same vertices (to 1e-15 m relative) and the same triangles as trimesh's shapes, outward
    and closed (a watertight mesh of trimesh's volume)."""
    v, f = mine()
    r = ref()
    rv, rf = np.asarray(r.vertices), np.asarray(r.faces)
    assert v.shape == rv.shape and f.shape == rf.shape and f.dtype == np.int64
    scale = np.abs(rv).max()
    key = lambda a: np.array(sorted(map(tuple, np.round(a / scale, 12))))  # noqa: E731
    assert np.abs(key(v) - key(rv)).max() == 0
    assert _triangles(v / scale, f) == _triangles(rv / scale, rf)
    assert _outward(v, f)
    m = trimesh.Trimesh(v, f, process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert m.volume == pytest.approx(r.volume, rel=1e-12)


def test_the_machines_meshes_need_no_trimesh():
    """body_meshes draws the machine's spheres and cylinders without importing trimesh (its
    import costs ~0.5 s)."""
    import subprocess
    import sys

    code = ("import sys; from kinematics import load_geometry; from sim import VirtualMachine; from sim.rrd import body_meshes; "
            "m = body_meshes(VirtualMachine(load_geometry()).model); "
            "assert 'trimesh' not in sys.modules and len(m) > 5, (sorted(m), 'trimesh' in sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)
