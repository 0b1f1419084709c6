"""The fast quasi-static engine (sim.engine) against the reference path (sim.reference): 1e-12 m.

The reference is the virtual machine as it was before the engine: the perturbation applied to a
copied MjSpec and compiled, each configuration started from its own kinematics.forward call and
projected by Newton's method with lstsq. The engine compiles once per structure, writes the edits
into model fields, starts from one batched forward and takes chord steps.
"""

import numpy as np
import pytest

import kinematics as kin
from conftest import random_motors
from sim import Perturbation, VirtualMachine, build_trajectory, inject, run_trajectory
from sim.engine import Engine, structure_of, template
from sim.machine import quasi_static
from sim.reference import ReferenceMachine
from sim.validation import ENSEMBLE_SOURCES

TOL = 1e-12  # m


def _deviation(a, b) -> float:
    parts = [a.tip_true - b.tip_true, a.lasers - b.lasers, a.encoders - b.encoders, a.pivots_true - b.pivots_true]
    parts += [a.balls[k] - b.balls[k] for k in a.balls]
    return max(float(np.max(np.abs(p))) for p in parts)


@pytest.fixture(scope="module")
def motors(geometry):
    return np.concatenate([kin.inverse(geometry, kin.measuring_points(geometry)),
                           random_motors(geometry, np.random.default_rng(31), 20)])


# one injection per source, systematic and random parts (the random ones per configuration)
SINGLE = {
    "es": inject("es", "a", offset=[1e-6, -2e-6, 5e-7], random={"offset": [3e-7, 3e-7, 3e-7]}),
    "eb": inject("eb", "b", offset=[4e-5, -1e-5], random={"offset": [1e-6, 1e-6]}),
    "em": inject("em", "c", gap=4e-6, random={"gap": 1e-6}),
    "ed": inject("ed", "a", bias=5e-5, random={"bias": 1e-5}),
    "ecos": inject("ecos", "b", tilt=[1e-3, 5e-4], random={"tilt": [1e-4, 1e-4]}),
    "eab": inject("eab", "c", offset=2e-4, angle=2.4e-4, random={"angle": 1e-5}),
    "etheta": inject("etheta", "a", rotation=[1.6e-4, -5e-5], random={"rotation": [1e-5, 1e-5]}),
    "ep": inject("ep", None, offset=[0.0, 3e-7, 1e-6], random={"offset": [1e-7, 1e-7, 1e-7]}),
    "motor_path": inject("motor_path", "b", position=[1e-5, -2e-5, 3e-6], tilt=[1e-4, -2e-4],
                         random={"position": [1e-6, 1e-6, 1e-6], "tilt": [1e-5, 1e-5]}),
}


@pytest.mark.parametrize("source", sorted(SINGLE))
def test_each_source_equals_the_reference(geometry, motors, source):
    p = Perturbation.of(SINGLE[source])
    for random in (False, True):
        a = VirtualMachine(geometry, p, seed=5).measure(motors, random=random)
        b = ReferenceMachine(geometry, p, seed=5).measure(motors, random=random)
        assert _deviation(a, b) <= TOL, (source, random)
        assert a.max_residual <= 1e-12
    if source == "em":  # the gap's side follows the approach in both
        a = VirtualMachine(geometry, p).measure(motors, approach=-1)
        b = ReferenceMachine(geometry, p).measure(motors, approach=-1)
        assert _deviation(a, b) <= TOL


@pytest.mark.parametrize("table", ["actual", "design"])
def test_drawn_machines_equal_the_reference(geometry, motors, table):
    for seed in (1, 2):
        p = Perturbation.draw(geometry, table, seed=seed, motor_path_sigma=(1e-5, 1e-4))
        vm, ref = VirtualMachine(geometry, p, seed=seed + 10), ReferenceMachine(geometry, p, seed=seed + 10)
        for _ in range(2):  # the second batch continues the first (noise stream, backlash side)
            assert _deviation(vm.measure(motors), ref.measure(motors)) <= TOL


def test_one_engine_for_many_machines_equals_one_machine_each(geometry, motors):
    """The ensembles' path: one shared engine per structure, machines loaded one after another."""
    z = motors[:30]
    for seed in range(4):
        p = Perturbation.draw(geometry, "actual", seed=seed, sources=ENSEMBLE_SOURCES)
        t = template(geometry, structure_of(p))
        e = Engine.shared(t)
        e.load(p)
        raw, _, _ = e.measure(t.prepare(z), rng=np.random.default_rng(seed + 100))
        a = quasi_static(t.layout, z, raw)
        b = ReferenceMachine(geometry, p, seed=seed + 100).measure(z)
        assert _deviation(a, b) <= TOL


def test_a_perturbed_dynamic_run_equals_the_reference(geometry):
    """Field edits + mj_setConst give the dynamics of the machine compiled from its edited spec,
    and one mujoco.rollout of the recording model records what the steps from Python record."""
    p = Perturbation.draw(geometry, "actual", seed=3, sources=ENSEMBLE_SOURCES)
    tr = build_trajectory("line", geometry, 0.05, 0.001)
    a = run_trajectory(VirtualMachine(geometry, p, seed=4), tr, noise=False)
    b = run_trajectory(ReferenceMachine(geometry, p, seed=4), tr, noise=False, loop=True)
    assert a.steps == b.steps
    for name in ("tip_true", "encoders", "lasers", "body_pos", "body_quat"):
        assert np.max(np.abs(getattr(a, name) - getattr(b, name))) <= TOL, name
    assert np.max(np.abs(a.residual - b.residual)) <= TOL


def test_an_explicit_spec_edited_between_two_machines_compiles_afresh(geometry):
    """VirtualMachine(spec=...) takes the spec as it is when the machine is built: a caller who
    edits it and builds another machine from the same object gets the edit (only the library's
    own never-edited specs, sim.template.share_spec, share a cached template)."""
    from sim.machine import machine_spec
    from sim.template import share_spec

    spec = machine_spec(geometry).copy()
    first = VirtualMachine(geometry, spec=spec)
    radius = float(first.model.geom("hub").size[0])
    spec.geom("hub").size = [2 * radius, 0.0, 0.0]
    second = VirtualMachine(geometry, spec=spec)
    assert second.template is not first.template
    assert second.model.geom("hub").size[0] == 2 * radius and first.model.geom("hub").size[0] == radius
    shared = share_spec(machine_spec(geometry).copy())
    assert VirtualMachine(geometry, spec=shared).template is VirtualMachine(geometry, spec=shared).template


def test_held_positions_reuse_the_batchs_sides_and_equal_a_fresh_computation(geometry, motors):
    """The backlash sides by motion are kept for the last batch and start (the same for every machine
    of an ensemble); each call's held positions equal the computation from scratch (the sides from
    the commands, each gap's half from the loaded machine), for two machines, another start and
    another batch."""
    def reference(engine, prep, side0, last0, extra):
        z = prep.motors
        n = len(z)
        step = np.sign(np.diff(np.concatenate([np.asarray(last0, float)[None], z]), axis=0))
        idx = np.maximum.accumulate(np.where(step != 0, np.arange(n)[:, None], -1), axis=0)
        side = np.where(idx >= 0, -step[np.maximum(idx, 0), np.arange(3)[None, :]], np.asarray(side0, float)[None, :])
        held = prep.guess[:, engine.layout.held_q].copy()
        col = {int(q): c for c, q in enumerate(engine.layout.held_q)}
        for i, (qa, _, _) in engine.layout.backlash.items():
            held[:, col[qa]] = side[:, i] * engine.half[i] + extra[:, i]
        return held, side[-1], z[-1]

    p1, p2 = (Perturbation.draw(geometry, "actual", seed=s) for s in (3, 4))
    tmpl = template(geometry, structure_of(p1))
    assert structure_of(p2) == tmpl.structure and tmpl.layout.backlash
    engine = Engine(tmpl)
    rng = np.random.default_rng(2)
    z = np.asarray(motors)
    preps = [tmpl.prepare(z), tmpl.prepare(z[::-1].copy())]
    calls = [(p1, preps[0], (-1.0, -1.0, -1.0), (0.0, 0.0, 0.0)), (p2, preps[0], (-1.0, -1.0, -1.0), (0.0, 0.0, 0.0)),
             (p2, preps[0], (1.0, -1.0, 1.0), tuple(z[3])), (p1, preps[1], (-1.0, -1.0, -1.0), (0.0, 0.0, 0.0)),
             (p1, preps[0], (-1.0, -1.0, -1.0), (0.0, 0.0, 0.0))]
    for pert, prep, side0, last0 in calls:
        engine.load(pert)
        extra = rng.normal(0, 1e-7, (len(z), 3))
        got = engine.held_positions(prep, side0, last0, None, extra)
        for a, b in zip(got, reference(engine, prep, side0, last0, extra)):
            np.testing.assert_array_equal(a, b)
        assert engine._sides[0] is prep and got[1].flags.writeable
