"""Injected errors: one edit per Table 1 source, by element name; the record says why."""

import json
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

import kinematics as kin
from sim import MACHINE_XML, SOURCES, Perturbation, UnknownElement, VirtualMachine, edits, inject

TAGS = {"site": {"site"}, "body": {"body"}, "geom": {"geom"}, "joint": {"joint"}, "sensor": {"rangefinder"}}

# one explicit perturbation per source: (function call on a spec, injection, measuring mode)
CASES = {
    "es": (lambda s: edits.spherical_joint(s, "a", [1e-6, -2e-6, 5e-7]), inject("es", "a", offset=[1e-6, -2e-6, 5e-7]), "encoder"),
    "eb": (lambda s: edits.runner_parallelism(s, "b", [2e-6, 1e-6]), inject("eb", "b", offset=[2e-6, 1e-6]), "paper"),
    "em": (lambda s: edits.motor_backlash(s, "c", 2e-6), inject("em", "c", gap=2e-6), "encoder"),
    "ed": (lambda s: edits.laser(s, "a", 1e-6, 1e-7), inject("ed", "a", bias=1e-6, random={"bias": 1e-7}), "encoder"),
    "ecos": (lambda s: edits.laser_cosine(s, "b", [1e-3, 5e-4]), inject("ecos", "b", tilt=[1e-3, 5e-4]), "encoder"),
    "eab": (lambda s: edits.abbe(s, "c", 2e-4, 2.4e-4), inject("eab", "c", offset=2e-4, angle=2.4e-4), "encoder"),
    "etheta": (lambda s: edits.leg_angle(s, "a", [1.6e-4, 0.0]), inject("etheta", "a", rotation=[1.6e-4, 0.0]), "paper"),
    "ep": (lambda s: edits.probe(s, [0.0, 3e-7, 1e-6]), inject("ep", None, offset=[0.0, 3e-7, 1e-6]), "encoder"),
    "motor_path": (lambda s: edits.motor_path(s, "b", [1e-5, 0, 0], [1e-4, 0]),
                   inject("motor_path", "b", position=[1e-5, 0, 0], tilt=[1e-4, 0]), "encoder"),
}


def _elements(xml):
    out = {}
    for el in ET.fromstring(xml).iter():
        name = el.get("name")
        if name is not None:
            kids = tuple((c.tag, c.get("name")) for c in el)
            out[(el.tag, name)] = (dict(el.attrib), kids)
    return out


def _base():
    spec = mujoco.MjSpec.from_file(str(MACHINE_XML))
    spec.meshdir = str(MACHINE_XML.parent / "assets")
    return spec


def test_every_source_has_a_case():
    assert set(CASES) == set(SOURCES)


@pytest.mark.parametrize("source", SOURCES)
def test_edit_changes_exactly_the_named_elements(source):
    spec = _base()
    before = _elements(spec.to_xml())
    edited = spec.copy()
    touched = CASES[source][0](edited)
    after = _elements(edited.to_xml())
    changed = {key for key in set(before) | set(after) if before.get(key) != after.get(key)}
    expected = {(tag, name) for kind, name in touched for tag in TAGS[kind]}
    assert changed, "the edit changed nothing"
    assert changed <= expected, f"changed {changed}, named {touched}"
    for kind, name in touched:
        assert any(k[1] == name and k[0] in TAGS[kind] for k in changed), f"{kind} {name} named but not changed"
    edited.compile()


@pytest.mark.parametrize("source", [s for s in SOURCES if s != "em"])
def test_edit_of_a_compiled_model_touches_only_the_named_rows(source):
    model = _base().compile()
    fields = ("site_pos", "site_quat", "geom_pos", "geom_quat", "body_pos", "body_quat", "jnt_axis", "sensor_noise")
    before = {f: getattr(model, f).copy() for f in fields}
    touched = CASES[source][0](model)
    ids = {kind: {getattr(model, kind)(name).id for k, name in touched if k == kind} for kind in TAGS}
    prefix = {"site": "site", "geom": "geom", "body": "body", "jnt": "joint", "sensor": "sensor"}
    for f in fields:
        rows = np.flatnonzero(np.any(np.atleast_2d((getattr(model, f) != before[f]).T).T, axis=-1)
                              if getattr(model, f).ndim > 1 else getattr(model, f) != before[f])
        assert set(rows) <= ids[prefix[f.split("_")[0]]], f"{f} rows {rows} changed"


@pytest.mark.parametrize("source", SOURCES)
def test_unknown_name_raises(source):
    spec = _base()
    for kind in ("site", "body", "geom", "joint", "sensor"):
        for el in getattr(spec, {"body": "bodies"}.get(kind, kind + "s")):
            if el.name:
                el.name = "renamed_" + el.name
    with pytest.raises(UnknownElement, match="has no"):
        CASES[source][0](spec)
    with pytest.raises(UnknownElement, match="nope"):
        edits.element(spec, "site", "nope")
    with pytest.raises(UnknownElement, match="nope"):
        edits.element(_base().compile(), "body", "nope")


def test_bad_values_raise():
    with pytest.raises(ValueError, match="leg"):
        edits.spherical_joint(_base(), "d", [0, 0, 0])
    with pytest.raises(ValueError, match="3 finite"):
        edits.probe(_base(), [0, 0])
    with pytest.raises(ValueError, match="unknown error source"):
        inject("ex", "a")
    with pytest.raises(ValueError, match="no parameter"):
        inject("es", "a", angle=1.0)
    with pytest.raises(ValueError, match="gap"):
        inject("em", "a", gap=-1e-6)


@pytest.fixture(scope="module")
def points():
    g = kin.load_geometry()
    tips = kin.measuring_points(g)
    return kin.inverse(g, tips)


@pytest.mark.parametrize("source", SOURCES)
def test_one_explicit_perturbation_per_source_changes_the_estimation_error(source, points):
    g = kin.load_geometry()
    _, injection, mode = CASES[source]
    z = points if mode == "encoder" else points + np.array([0.03, -0.02, 0.0])  # no level pivots
    clean = VirtualMachine(g).measure(z).estimation_error(g, mode)
    vm = VirtualMachine(g, Perturbation.of(injection), seed=1)
    q = vm.measure(z)
    err = q.estimation_error(g, mode)
    assert q.max_residual <= 1e-12
    threshold = 1e-9 if source == "eb" and mode == "encoder" else 2e-8
    assert np.max(np.abs(err - clean)) > threshold
    record = vm.perturbation.to_dict()
    json.dumps(record)
    (entry,) = record["injections"]
    assert entry["source"] == source
    assert record["origin"] == "explicit"
    names = {"es": "pivot_a", "eb": "runner_pivot_b", "em": "backlash_c", "ed": "laser_origin_a",
             "ecos": "laser_origin_b", "eab": "reflector_c", "etheta": "leg_a", "ep": "site tip",
             "motor_path": "motor_b"}
    assert names[source] in entry["why"]


def test_abbe_and_cosine_errors_come_out_of_the_rangefinder():
    g = kin.load_geometry()
    z = np.zeros(3)
    clean = VirtualMachine(g).measure(z).lasers
    off, ang = 2e-4, 50 * np.pi / 180 / 3600
    ab = VirtualMachine(g, Perturbation.of(inject("eab", "c", offset=off, angle=ang))).measure(z).lasers
    assert ab[2] - clean[2] == pytest.approx(off * np.tan(ang), rel=1e-5)  # 48 nm (§5.7)
    assert np.array_equal(ab[:2], clean[:2])
    phi = 1e-3
    cos = VirtualMachine(g, Perturbation.of(inject("ecos", "a", tilt=[phi, 0.0]))).measure(z).lasers
    assert cos[0] - clean[0] == pytest.approx(clean[0] * (1 / np.cos(phi) - 1), rel=1e-5)
    bias = VirtualMachine(g, Perturbation.of(inject("ed", "b", bias=3e-6))).measure(z).lasers
    assert bias[1] - clean[1] == pytest.approx(3e-6, abs=1e-12)


def test_table_draws_are_seeded_and_split(geometry):
    a = Perturbation.draw(geometry, "actual", seed=4)
    b = Perturbation.draw(geometry, "actual", seed=4)
    c = Perturbation.draw(geometry, "actual", seed=5)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())
    assert json.dumps(a.to_dict()) != json.dumps(c.to_dict())
    assert {i.source for i in a.injections} == set(SOURCES)
    ed = [i for i in a.injections if i.source == "ed"]
    sigma = geometry.error_table("actual").ed / 3
    assert all(float(i.random["bias"]) == pytest.approx(sigma * np.sqrt(0.5)) for i in ed)
    es = [i for i in a.injections if i.source == "es"]
    assert all(np.all(i.random["offset"] == 0) for i in es)  # all systematic by default
    full = Perturbation.draw(geometry, "actual", seed=4, random_share={"es": 1.0})
    es = [i for i in full.injections if i.source == "es"]
    assert all(np.all(i.systematic["offset"] == 0) for i in es)
    with pytest.raises(ValueError, match="random_share"):
        Perturbation.draw(geometry, "actual", random_share={"es": 2.0})
    assert Perturbation.none().describe().startswith("no injected")


@pytest.mark.parametrize("share", [None, {"es": 0.3, "eb": 1.0, "etheta": 0.2, "ep": 0.5, "eab": 0.4, "ed": 0.0},
                                   {"em": 0.0}])
def test_drawn_injections_know_their_random_parts(geometry, share):
    """A draw sets each injection's has_random as it builds it; it is the property's own definition
    (any nonzero random sigma), and the random sigmas are the full arrays of their parameters."""
    from sim.perturb import PARAMETERS

    pert = Perturbation.draw(geometry, "actual", seed=11, random_share=share,
                             sources=tuple(SOURCES), motor_path_sigma=(1e-6, 2e-6))
    flags = []
    for inj in pert.injections:
        assert "has_random" in inj.__dict__  # set by the draw, not computed on first use
        assert inj.has_random == any(np.any(v != 0) for v in inj.random.values()), inj.source
        for k, shape in PARAMETERS[inj.source].items():
            assert inj.random[k].shape == shape and not inj.random[k].flags.writeable
        flags.append(inj.has_random)
    assert any(flags) and (share is None or not all(flags))  # both kinds occur
    # an explicit injection computes it on first use
    assert inject("ed", "a", bias=1e-6, random={"bias": 1e-8}).has_random
    assert not inject("ed", "a", bias=1e-6).has_random
