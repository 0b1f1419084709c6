"""The probing model on the twin and the acceptance tests' figures with known answers.

The touch: the trigger distance to 1e-12 m, the twin's geoms equal the artefacts' exact shapes,
the ball that touches is the one an ep offset moves, misses and edges are refused. The length
test with a known common error of the laser dead distances gives the E that error implies,
derived here from the kinematics alone (the nominal machine's noise floor:
tests/test_cli_metrology.py). The E_n coverage check passes
and fails for a halved uncertainty; its premise, U = 2u a 95 % statement for the validation
tasks' output distributions. The calibration record round trip.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from errors.calibration import geometry_vector
from errors.metrology import (DEFAULT_BACKLASH_RANDOM_SHARE, DEFAULT_LASER_RANDOM_SHARE, MachineKnowledge,
                              backlash_sigmas, binomial_interval, distance_task, flat, sphere_shape, sphere_task, task_errors,
                              task_uncertainty)
from kinematics import forward, home_pose, inverse, load_geometry, trilaterate, trilateration_jacobians
from sim import DEFAULT_RANDOM_SHARE, Perturbation, inject
from sim.calibration import SimMachine, full_calibration
from sim.metrology import (MachineUnderTest, en_coverage, length_test, read_record, record_path,
                           validation_tasks, write_record)
from sim.probing import ArtefactOutOfWorkspace, Prober, ProbingError

G = load_geometry()
C = home_pose(G).tip
P = G.probe


def test_a_touch_triggers_at_the_pre_travel_on_the_exact_surface():
    task = sphere_task(C, 0.02, 9)
    pr = Prober(G, task.shapes)
    touches = pr.run(task.plan)
    shape = task.shapes[0]
    for t in touches:
        assert abs(t.distance + P.pretravel) <= 1e-12
        # at the latch the ball has moved v tau further in; the twin's sphere is the exact shape
        assert abs(shape.signed_distance(t.centre_true) - P.tip_radius + P.pretravel + P.overtravel) <= 1e-12
        assert np.max(np.abs(t.centre - t.centre_true)) <= 1e-12  # nominal model of the nominal machine
    d = task.value(np.array([t.centre for t in touches]), P)
    assert abs(d - task.true_value) <= 1e-12


@pytest.mark.parametrize("mode", ["mechanism", "fused"])
def test_the_frame_modes_record_the_nominal_machines_touches_exactly(mode):
    """On consistent readings (the nominal twin, no noise) every mode's estimate is the true centre;
    with Table 1's design errors the modes differ, each by its own error."""
    task = sphere_task(C, 0.02, 5)
    nominal = MachineUnderTest.from_values(G, "nominal").with_mode(mode)
    pr = dataclasses.replace(nominal, pretravel_sigma=0.0).prober(task.shapes, seed=1)
    for t in pr.run(task.plan):
        assert np.max(np.abs(t.centre - t.centre_true)) <= 1e-11
    with pytest.raises(ProbingError, match="reading model"):
        Prober(G, task.shapes, mode="fused")
    drawn = MachineUnderTest.from_values(G, "actual", seed=1)
    enc, other = (drawn.with_mode(m).prober(task.shapes, seed=2).touch(
        task.plan.targets[0], task.plan.surface[0], task.plan.normal[0], task.plan.approach[0]) for m in ("encoder", mode))
    assert np.array_equal(enc.centre_true, other.centre_true)  # the same machine and touch
    assert np.linalg.norm(enc.centre - other.centre) > 1e-7  # each mode its own estimate of it


def test_the_ball_that_touches_is_the_one_an_ep_offset_moves():
    offset = np.array([2e-6, -1e-6, 0.5e-6])
    box = flat("face", C + [0, 0, -0.02], (0, 0, 1.0), 0.03, 0.01)
    pr = Prober(G, [box], perturbation=Perturbation.of(inject("ep", offset=offset)))
    t = pr.touch("face", C + [0.003, 0.002, -0.02], np.array([0, 0, 1.0]), np.array([0, 0, -1.0]))
    assert abs(box.signed_distance(t.centre_true) - P.tip_radius + P.pretravel + P.overtravel) <= 1e-12
    # the measuring model sees the apex, the ball is offset from it by R offset
    assert np.linalg.norm(t.centre_true - t.centre) == pytest.approx(np.linalg.norm(offset), abs=1e-12)


def test_misses_edges_and_bad_random_parts_are_refused():
    s = sphere_shape("ball", C, 0.02)
    pr = Prober(G, [s])
    with pytest.raises(ProbingError, match="misses the artefact"):  # aimed 12 mm beside the centre, passes by
        pr.touch("ball", C + [0.012, 0.0, 0.0 + 0.0115], np.array([0, 0, 1.0]), np.array([0, 0, -1.0]))
    box = flat("face", C + [0, 0, -0.02], (0, 0, 1.0), 0.03, 0.01)
    pr = Prober(G, [box])
    with pytest.raises(ProbingError, match="edge or another face"):  # 0.5 mm beyond the face's edge
        pr.touch("face", C + [0.0155, 0, -0.02], np.array([0, 0, 1.0]), np.array([0, 0, -1.0]))
    with pytest.raises(ProbingError, match="moves the mechanism"):
        Prober(G, [box], perturbation=Perturbation.of(inject("es", "a", random={"offset": [1e-7, 0, 0]})))
    pr = Prober(G, [box], perturbation=Perturbation.of(inject("em", "b", gap=1e-6, random={"gap": 2e-7})))
    assert pr.encoder_sigma.tolist() == [0.0, 2e-7, 0.0]  # em's repeatability becomes encoder noise
    far = sphere_task(C + [0, 0, 0.2], 0.02)
    with pytest.raises(ArtefactOutOfWorkspace, match="outside the workspace"):
        Prober(G, far.shapes).run(far.plan)


def _pretravel_floor(test):
    """-(dp_A + dp_B) of every measurement, from its two touches."""
    pairs = [(a, b) for group in test.touches for a, b in zip(group[0::2], group[1::2])]
    return np.array([-(a.pretravel - P.pretravel) - (b.pretravel - P.pretravel) for a, b in pairs])


def test_a_common_dead_distance_error_gives_the_e0_it_implies():
    """The measuring model's dead distances all delta too long: every leg length reads delta long, so a
    ball centre c is recorded at trilaterate(p(z(c)), l(c) + delta) and a length along u errs by
    E = u.(e(c_B) - e(c_A)) - (dp_A + dp_B), e(c) the recorded minus true centre; to first order
    E = delta u.(g(c_B) - g(c_A)), g = sum_i d tip / d l_i, a scale error along each direction."""
    delta = 5e-6
    wrong = G.with_changes(dead_distance=G.dead_distance + delta)
    machine = MachineUnderTest(G, Perturbation.none(), wrong, G.error_table("design").ep / 3, None, 7, "dead distances")
    test = length_test(machine, repeats=1)  # one repeat: 35 measurements
    pairs = [(a, b) for group in test.touches for a, b in zip(group[0::2], group[1::2])]
    a_true = np.array([a.centre_true for a, _ in pairs])
    b_true = np.array([b.centre_true for _, b in pairs])
    u = np.array([b.normal for _, b in pairs])

    def recorded(c):
        pose = forward(G, inverse(G, c))
        return trilaterate(pose.pivots, pose.lengths + delta)

    implied = np.sum(u * ((recorded(b_true) - b_true) - (recorded(a_true) - a_true)), -1) + _pretravel_floor(test)
    assert np.max(np.abs(test.evaluation.errors - implied)) <= 1e-11

    def g(c):
        pose = forward(G, inverse(G, c))
        return trilateration_jacobians(pose.tip, pose.pivots, pose.lengths)[0].sum(-1)

    first = delta * np.sum(u * (g(b_true) - g(a_true)), -1)
    assert np.max(np.abs(first - (implied - _pretravel_floor(test)))) <= 0.01 * np.max(np.abs(first))
    assert test.evaluation.e0_max > 5 * np.max(np.abs(_pretravel_floor(test)))  # the scale error dominates


def test_the_en_coverage_check_fails_for_a_halved_uncertainty():
    task = distance_task(C + [-0.035, -0.03, -0.025], C + [0.035, 0.03, 0.025], 0.01, 0.01, name="gauge")
    res = en_coverage(G, machines=60, states=("nominal",), tasks=(task,), nominal_trials=20_000, seed=1)
    assert res.passed, res.to_dict()["en_coverage"]
    halved = res.rescaled(0.5)
    assert not halved.passed and halved.checks[0].fraction_within < halved.checks[0].interval99[0]
    d = res.to_dict()["en_coverage"][0]
    assert {"task", "state", "machines", "fraction_within", "interval99"} <= set(d) and d["machines"] == 60
    # the interval is about the probability the shared uncalibrated U claims (its run's fraction within U)
    claim = res.values[("distance", "nominal")][3]
    assert np.all(claim == claim[0]) and 0.94 < claim[0] < 0.97 and d["claimed_coverage_mean"] == pytest.approx(claim[0], rel=1e-12)
    assert tuple(d["interval99"]) == binomial_interval(60, float(claim[0]))
    assert np.array_equal(halved.checks[0].claimed, claim)  # a halved U still claims what U claimed


def _within_U(task, know, seed, trials=20_000):
    """The fraction of the virtual CMM's own trials inside mean error +- U (its stated U = 2u)."""
    unc = task_uncertainty(task, know, P, np.random.default_rng(seed), trials=trials)
    e = task_errors(task, know, P, np.random.default_rng(seed + 1), trials)
    return float(np.mean(np.abs(e - unc.mean_error) <= unc.U))


def test_the_validation_tasks_u_is_a_normal_k2_statement():
    """The E_n check counts |E_n| <= 1 against the probability each U claims, its own trials'
    fraction within U (errors.metrology.coverage; U is not the half-width of an S1 interval).
    For the validation tasks' uncalibrated output (actual values, laser noise over 25 / 2 / 9
    touches) that probability, measured on fresh trials, is the normal's 0.9545, not 0.95 (band:
    +- 4.4 sd of 20 000 trials);
    an output that is one uniform input (a distance whose only error is the common length error)
    lies inside +- 2u entirely (+- sqrt(3) u), and the same band refuses it."""
    know = MachineKnowledge.from_table(G, "actual")
    for k, task in enumerate(validation_tasks(G)):
        assert 0.948 <= _within_U(task, know, 10 * k) <= 0.961, task.kind
    uniform = MachineKnowledge(G, np.zeros((21, 21)), sigma_laser=0.0, sigma_encoder=0.0, sigma_pretravel=0.0,
                               sigma_common_length=1e-6, distribution="uniform")
    assert _within_U(validation_tasks(G)[1], uniform, 7) == 1.0


def test_the_machine_under_test_follows_the_epsilon_sigma_rule():
    """u(ep) = ErrorSources.standard_uncertainty(ep) for the pre-travel, drawn from the column's
    distribution: uniform, every touch's pre-travel within p0 +- ep (30 normal draws of that sigma
    would leave it with probability 0.92)."""
    from kinematics import standard_uncertainty

    g = G.with_changes(error_tables={k: dataclasses.replace(v, distribution="uniform")
                                     for k, v in G.error_tables.items()})
    ep = g.error_table("actual").ep
    m = MachineUnderTest.from_values(g, "actual", seed=2)
    assert m.pretravel_sigma == standard_uncertainty(ep, "uniform") and m.distribution == "uniform"
    assert MachineUnderTest.from_values(G, "actual").pretravel_sigma == standard_uncertainty(ep)
    box = flat("face", C + [0, 0, -0.02], (0, 0, 1.0), 0.03, 0.01)
    pr = m.with_mode("encoder").prober([box], seed=3)
    dp = np.array([pr.touch("face", C + [0.001 * k - 0.015, 0, -0.02], np.array([0, 0, 1.0]),
                            np.array([0, 0, -1.0])).pretravel for k in range(30)]) - P.pretravel
    assert np.max(np.abs(dp)) <= ep and np.std(dp) > 0.5 * m.pretravel_sigma


def test_the_en_coverage_is_the_same_on_one_and_two_workers():
    """Each machine a task with spawned seeds: bit-identical here, on 1 and on 2 local workers, and a
    machine's numbers do not depend on how many machines there are."""
    from sim import executor

    task = distance_task(C + [-0.035, -0.03, -0.025], C + [0.035, 0.03, 0.025], 0.01, 0.01, name="gauge")
    kw = dict(values="design", seed=5, tasks=(task,), trials=200, nominal_trials=2000, poses=24, repeats=1)
    here = en_coverage(G, machines=2, **kw)
    with executor(2) as two:
        assert two.kind == "processes"
        there = en_coverage(G, machines=2, executor=two, **kw)
    with executor(1) as one:
        fewer = en_coverage(G, machines=1, executor=one, **kw)
    for key, cols in here.values.items():
        for a, b, c in zip(cols, there.values[key], fewer.values[key]):
            assert np.array_equal(a, b) and np.array_equal(a[:1], c), key
    assert here.to_dict()["en_coverage"] == there.to_dict()["en_coverage"]
    assert {c.state for c in here.checks} == {"nominal", "calibrated"}


def test_the_knowledge_uses_the_twins_laser_share():
    assert DEFAULT_LASER_RANDOM_SHARE == DEFAULT_RANDOM_SHARE["ed"]
    assert DEFAULT_BACKLASH_RANDOM_SHARE == DEFAULT_RANDOM_SHARE["em"]


def test_the_virtual_cmm_predicts_the_twins_backlash_bias():
    """Twins with the backlash alone (Table 1 actual em, the twin's draw: a half gap |N| per motor
    and its random part; no pre-travel variation) measure the three validation tasks; the mean
    error over 12 machines agrees with the virtual CMM's mean error for the same knowledge (the
    lag along each motor's motion, :class:`errors.metrology.MachineKnowledge`) to 3 standard errors,
    and lies more than 3 standard errors from the zero a zero-mean encoder noise of the same rms
    predicts (the bias unmodelled). Measured here: sphere -0.61 +- 0.08 um (predicted -0.56),
    distance -0.44 +- 0.11 (-0.53), plane -0.176 +- 0.028 (-0.188); the spread over the machines
    0.28 / 0.38 / 0.099 um against the predicted u 0.29 / 0.38 / 0.097 um."""
    tasks = validation_tasks(G)
    shapes = [s for task in tasks for s in task.shapes]
    t = G.error_table("actual")
    n = 12
    errors = np.empty((n, len(tasks)))
    for i in range(n):
        pert = Perturbation.draw(G, "actual", seed=400 + i, sources=("em",))
        pr = Prober(G, shapes, perturbation=pert, seed=i)
        for k, task in enumerate(tasks):
            errors[i, k] = task.value(np.array([x.centre for x in pr.run(task.plan)]), P) - task.true_value
    lag = MachineKnowledge(G, np.zeros((21, 21)), sigma_laser=0.0, sigma_pretravel=0.0,
                           **backlash_sigmas(t.standard_uncertainty(t.em)))
    noise = dataclasses.replace(lag, sigma_encoder=t.standard_uncertainty(t.em), sigma_backlash=0.0)
    for k, task in enumerate(tasks):
        mean, se = errors[:, k].mean(), errors[:, k].std(ddof=1) / np.sqrt(n)
        predicted = task_uncertainty(task, lag, P, np.random.default_rng(k), trials=20_000)
        unmodelled = task_uncertainty(task, noise, P, np.random.default_rng(k), trials=20_000)
        assert abs(mean - predicted.mean_error) <= 3 * se, (task.kind, mean, predicted.mean_error, se)
        assert abs(mean - unmodelled.mean_error) > 3 * se, (task.kind, mean, unmodelled.mean_error, se)
        assert predicted.mean_error < 0  # every task reads short: each touch is recorded ahead of the ball


def test_the_calibration_record_rebuilds_the_machine(tmp_path):
    rng = np.random.default_rng(4)
    machine = SimMachine.draw(G, "actual", rng)
    cal, _ = full_calibration(machine, poses=12, pool=60, repeats=1, rng=rng)
    out = tmp_path / "cal.toml"
    out.write_text(cal.geometry.to_toml())
    write_record(record_path(out), cal, machine, values="actual", seed=4, kind="mujoco", poses=12, repeats=1,
                 nominal_file=G.source)
    assert record_path(out).name == "cal.state.json"
    rec = read_record(out)
    mut = MachineUnderTest.from_record(load_geometry(out), rec)
    assert mut.measuring.probe == G.probe
    assert np.allclose(geometry_vector(mut.measuring), geometry_vector(cal.geometry), rtol=0, atol=1e-15)
    assert np.array_equal(mut.knowledge.covariance, 0.5 * (cal.covariance + cal.covariance.T))
    mine = {(i.source, i.leg): i for i in machine.perturbation.injections}
    for inj in mut.perturbation.injections:
        for k, v in inj.systematic.items():
            assert np.array_equal(v, mine[(inj.source, inj.leg)].systematic[k])
    out.write_text(G.to_toml())  # the record no longer belongs to the machine file
    with pytest.raises(ValueError, match="stale"):
        read_record(out)


_TOUCH_FIELDS = ("target", "surface", "normal", "approach", "start", "pretravel", "s", "distance", "evaluations",
                 "motors", "encoders", "lasers", "centre_true", "centre")


def _same_touches(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for f in _TOUCH_FIELDS:
            assert np.array_equal(getattr(x, f), getattr(y, f)), f


@pytest.mark.parametrize("sources", [None, ("ed", "es", "eb")], ids=["table1-with-backlash", "no-backlash"])
def test_the_batched_touches_are_the_sequential_ones_to_the_bit(sources):
    """Prober.run searches the touches of a plan together (one batched inverse, nominal start and
    solve per step) and latches them in one batch, Prober.run_plans several plans so; every
    recorded touch, the draws after it and the backlash history are the sequential reference's
    (Prober.touch one after another) to the bit: a sphere, a distance and a plane on a Table 1
    twin with backlash and noise (pre-travel variation, laser noise, em repeatability), and on
    one without backlash."""
    tasks = validation_tasks(G)
    small = (sphere_task(C + [0.02, -0.015, -0.02], G.artefacts.sphere_diameter, 7, name="s7"),) + tasks[1:]
    shapes = [s for task in small for s in task.shapes]
    t = G.error_table("actual")
    kw = dict(perturbation=Perturbation.draw(G, "actual", seed=3, **({} if sources is None else {"sources": sources})),
              pretravel_sigma=t.standard_uncertainty(t.ep), seed=11)
    fast, ref, together = Prober(G, shapes, **kw), Prober(G, shapes, **kw), Prober(G, shapes, **kw)
    assert fast.vm.has_backlash == (sources is None)
    all_at_once = together.run_plans([task.plan for task in small])  # the three plans in one batch
    for task, touches in zip(small, all_at_once):
        expected = ref.run(task.plan, batched=False)
        _same_touches(fast.run(task.plan), expected)
        _same_touches(touches, expected)
        assert np.array_equal(fast.vm._side, ref.vm._side) and np.array_equal(fast.vm._last, ref.vm._last)
        assert fast.evaluations == ref.evaluations
    assert fast.batched_runs == together.batched_runs == len(small) and ref.batched_runs == 0
    for pr in (fast, together):
        assert np.array_equal(pr.vm._side, ref.vm._side) and np.array_equal(pr.vm._last, ref.vm._last)
        assert pr.evaluations == ref.evaluations
        assert np.array_equal(pr.vm.data.qpos, ref.vm.data.qpos)  # the twin holds the last latch
    draws = ref.rng.standard_normal(4), ref.vm.rng.standard_normal(4)
    for pr in (fast, together):
        assert np.array_equal(pr.rng.standard_normal(4), draws[0])
        assert np.array_equal(pr.vm.rng.standard_normal(4), draws[1])


def test_a_failing_touch_in_a_batch_raises_the_sequential_error():
    """A plan whose third touch misses the artefact: the batch rewinds and the reference raises its
    own error; a plan after it runs batched again, as it would have run alone."""
    from errors.metrology import TouchPlan

    s = sphere_shape("ball", C, 0.02)
    up, tilted = np.array([0, 0, 1.0]), np.array([np.sin(0.3), 0.0, np.cos(0.3)])
    normal = np.array([up, tilted, up])
    surface = np.array([C + 0.01 * up, C + 0.01 * tilted, C + [0.012, 0.0, 0.0115]])  # the third passes by
    bad = TouchPlan(("ball",) * 3, surface, normal, -normal)
    good = TouchPlan(("ball",) * 2, surface[:2], normal[:2], -normal[:2])
    pr = Prober(G, [s], pretravel_sigma=1e-7, seed=2)
    with pytest.raises(ProbingError, match="misses the artefact"):
        pr.run(bad)
    assert pr.batched_runs == 0
    ref = Prober(G, [s], pretravel_sigma=1e-7, seed=2)
    with pytest.raises(ProbingError, match="misses the artefact"):
        ref.run(bad, batched=False)
    _same_touches(pr.run(good), ref.run(good, batched=False))
    assert pr.batched_runs == 1
    with pytest.raises(ProbingError, match="misses the artefact"):  # plans together: the same error
        Prober(G, [s], pretravel_sigma=1e-7, seed=2).run_plans([good, bad])


def _laser_miss_prober(radius=None):
    """A prober on the nominal twin whose laser a is tilted by 2 mrad and whose reflector a has
    ``radius`` (every other geom invisible to the rays, so that a beam past the reflector reads
    -1): the beam's offset on the reflector face shrinks as the probe moves along -x."""
    import mujoco

    pr = Prober(G, [sphere_shape("ball", C, 0.02)], seed=2)
    m = pr.vm.model
    for g in range(m.ngeom):
        if not m.geom(g).name.startswith("reflector"):
            m.geom_rgba[g, 3], m.geom_matid[g] = 0.0, -1
    sid, gid = m.site("laser_origin_a").id, m.geom("reflector_a").id
    turn, out = np.zeros(4), np.zeros(4)
    mujoco.mju_axisAngle2Quat(turn, np.array([0.0, 1.0, 0.0]), 2e-3)
    mujoco.mju_mulQuat(out, m.site_quat[sid].copy(), turn)
    m.site_quat[sid] = out
    if radius is not None:
        m.geom_size[gid, 0] = radius
    return pr, sid, gid


def test_a_laser_miss_during_the_search_raises_the_sequential_error():
    """The reference measures every evaluation of the trigger search quasi-statically, which
    raises where a laser beam misses its reflector; the batched touches check the same readings
    and leave it to the reference: a beam that misses at the path's start (s = 0) and hits from
    the contact on (the latch's reading is valid) raises the reference's error, not a touch."""
    from errors.metrology import TouchPlan
    from sim import SimError

    n = np.array([1.0, 0.0, 0.0])
    plan = TouchPlan(("ball",), (C + 0.01 * n)[None], n[None], -n[None])
    start = C + 0.01 * n + (P.tip_radius + P.approach_distance) * n
    pr, sid, gid = _laser_miss_prober()
    offsets = []
    for s in (0.0, P.approach_distance):  # the beam's offset from the reflector's axis at s
        reading = pr.vm.measure(inverse(G, start - s * n, check_limits=False), random=False).lasers[0]
        d = pr.vm.data
        r = d.site_xpos[sid] + reading * d.site_xmat[sid].reshape(3, 3)[:, 2] - d.geom_xpos[gid]
        axis = d.geom_xmat[gid].reshape(3, 3)[:, 2]
        offsets.append(float(np.linalg.norm(r - (r @ axis) * axis)))
    assert offsets[0] > offsets[1]
    radius = 0.5 * sum(offsets)
    pr, _, _ = _laser_miss_prober(radius)
    assert np.all(pr.vm.measure(inverse(G, start - P.approach_distance * n, check_limits=False), random=False)
                  .lasers > 0)  # the contact and the latch see the reflector ...
    with pytest.raises(SimError, match="missed its reflector") as ref_err:  # ... the start does not
        _laser_miss_prober(radius)[0].run(plan, batched=False)
    pr, _, _ = _laser_miss_prober(radius)
    with pytest.raises(SimError, match="missed its reflector") as err:
        pr.run(plan)
    assert str(err.value) == str(ref_err.value) and pr.batched_runs == 0


def test_a_bug_in_the_batched_touches_is_not_hidden_by_the_fallback(monkeypatch):
    """The batched path leaves a plan to the reference on its own refusal or a library error (the
    reference raises it for the same inputs); any other exception is a bug and propagates, from
    Prober.run and Prober.run_plans alike."""
    from errors.metrology import TouchPlan
    from kinematics import OutOfWorkspace

    n = np.array([0.0, 0.0, 1.0])
    plan = TouchPlan(("ball",), (C + 0.01 * n)[None], n[None], -n[None])
    shapes = [sphere_shape("ball", C, 0.02)]

    def bug(*args, **kwargs):
        raise RuntimeError("a bug in the batched path")

    monkeypatch.setattr(Prober, "_run_batched", bug)
    with pytest.raises(RuntimeError, match="a bug"):
        Prober(G, shapes).run(plan)
    with pytest.raises(RuntimeError, match="a bug"):
        Prober(G, shapes).run_plans([plan])

    def refused(*args, **kwargs):
        raise OutOfWorkspace("leg_length", "the library's error: the reference decides")

    monkeypatch.setattr(Prober, "_run_batched", refused)
    pr, ref = Prober(G, shapes), Prober(G, shapes)
    _same_touches(pr.run(plan), ref.run(plan, batched=False))
    _same_touches(pr.run_plans([plan])[0], ref.run(plan, batched=False))
    assert pr.batched_runs == 0


def test_a_motion_order_other_than_predicted_falls_back_to_the_sequential_touches(monkeypatch):
    """The batched touches predict each touch's backlash sides from the previous touch's first
    contact (s = L) and check the prediction against its latch; a second touch that starts
    between the first one's contact and latch (each motor moves the other way from the latch than
    from the contact) is refused by that check alone: the plan runs as the reference, bit for bit,
    and is not counted as batched."""
    from errors.metrology import TouchPlan

    t = G.error_table("actual")
    kw = dict(perturbation=Perturbation.draw(G, "actual", seed=3), pretravel_sigma=t.standard_uncertainty(t.ep),
              seed=11)
    n1, n2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    ball = sphere_shape("ball", C, 0.02)
    first = TouchPlan(("ball",), (C + 0.01 * n1)[None], n1[None], -n1[None])
    s1 = Prober(G, [ball], **kw).run(first, batched=False)[0]
    assert abs(s1.s + P.overtravel - P.approach_distance) > 1e-6  # the latch is not at the first contact
    middle = s1.start - n1 * 0.5 * (P.approach_distance + s1.s + P.overtravel)  # between contact and latch
    surface2 = middle - (P.tip_radius + P.approach_distance) * n2
    side = sphere_shape("side", surface2 - 0.005 * n2, 0.01)  # diameter 10 mm
    plan = TouchPlan(("ball", "side"), np.array([C + 0.01 * n1, surface2]), np.array([n1, n2]),
                     -np.array([n1, n2]))
    shapes = [ball, side]
    ref = Prober(G, shapes, **kw)
    expected = ref.run(plan, batched=False)
    assert np.array_equal(expected[1].start, middle) and expected[0].s == s1.s
    refusals = []
    batched = Prober._run_batched

    def spy(self, *args):
        try:
            return batched(self, *args)
        except Exception as e:
            refusals.append(e)
            raise

    monkeypatch.setattr(Prober, "_run_batched", spy)
    # run_plans: the plans together, then (refused) plan by plan as run does: refused twice
    for run, tries in ((lambda pr: pr.run(plan), 1), (lambda pr: pr.run_plans([plan])[0], 2)):
        pr = Prober(G, shapes, **kw)
        _same_touches(run(pr), expected)
        assert pr.batched_runs == 0 and pr.evaluations == ref.evaluations
        assert np.array_equal(pr.vm._side, ref.vm._side) and np.array_equal(pr.vm._last, ref.vm._last)
        assert pr.rng.bit_generator.state == ref.rng.bit_generator.state  # the same draws, rewound and redone
        assert pr.vm.rng.bit_generator.state == ref.vm.rng.bit_generator.state
        assert [str(e) for e in refusals] == ["the order of motion differs from its prediction"] * tries
        refusals.clear()
    assert Prober(G, shapes, **kw).run(TouchPlan(("side",), surface2[None], n2[None], -n2[None]))  # alone: batched
