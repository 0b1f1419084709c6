"""sim.stl: the machine's STL assets without trimesh, byte for byte trimesh's (sim.mjcf.meshes)."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

import kinematics as kin
from sim.mjcf import meshes
from sim.stl import annulus_stl, box_stl, mesh_assets


def _reference(geometry):
    return {name + ".stl": mesh.export(file_type="stl") for name, mesh in meshes(geometry).items()}


def _changed(g, wall=0.0, outer=0.0, stroke=0.0, extent=(0.0, 0.0)):
    legs = g.physics.legs
    legs = dataclasses.replace(legs, wall=legs.wall + wall, outer_diameter=legs.outer_diameter + outer,
                               extent=(legs.extent[0] + extent[0], legs.extent[1] + extent[1]))
    lo, hi = g.motor_stroke
    return g.with_changes(physics=dataclasses.replace(g.physics, legs=legs), motor_stroke=(lo - stroke, hi + stroke))


@pytest.mark.parametrize("change", [{}, {"wall": 1e-4}, {"wall": -3.7e-6}, {"outer": 2.3e-3, "extent": (0.01, -0.02)},
                                    {"stroke": 0.0137}])
def test_assets_equal_trimesh_bytes(change):
    g = _changed(kin.load_geometry(), **change)
    ref = _reference(g)
    new = mesh_assets(g)
    assert sorted(new) == sorted(ref)
    for name in ref:
        assert new[name] == ref[name], name


def test_committed_assets_are_these():
    from sim.mjcf import MACHINE_XML

    for name, data in mesh_assets(kin.load_geometry()).items():
        assert (MACHINE_XML.parent / "assets" / name).read_bytes() == data


def test_shapes_against_trimesh_directly():
    import trimesh

    for args in ((0.004, 0.0061, 0.33, 24, 0.17), (0.5, 0.56, 0.02, 48, 0.0), (0.01, 0.02, 0.04, 7, -1e-9)):
        m = trimesh.creation.annulus(r_min=args[0], r_max=args[1], height=args[2], sections=args[3])
        m.apply_translation([0, 0, args[4]])
        assert annulus_stl(*args) == m.export(file_type="stl")
    assert box_stl((0.02, 0.04, 0.3)) == trimesh.creation.box((0.02, 0.04, 0.3)).export(file_type="stl")
    # a changed box is not the same bytes (the comparison can fail)
    assert box_stl((0.02, 0.04, 0.3)) != box_stl((0.02, 0.04, 0.31))


def test_machine_spec_does_not_import_trimesh():
    code = ("import sys, kinematics as kin; from sim import machine_spec; from sim.validation import tubes_changed; "
            "g = tubes_changed(kin.load_geometry(), {'dwall': 1e-5}); machine_spec(g, frame='elastic').compile(); "
            "print('trimesh' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
