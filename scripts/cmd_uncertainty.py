"""``tetracmm uncertainty``: a task measured on the twin and its uncertainty by a virtual CMM
(ISO/TS 15530-4); ``--validate``: the E_n coverage over many machines with known truth."""

from __future__ import annotations

from pathlib import Path

from .common import (Progress, UsageError, add_executor_arguments, dump_json, finite_float, int_at_least, load,
                     make_executor, seed)
from .outputs import Outputs

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("uncertainty", help="task-specific uncertainty by simulation (a virtual CMM, ISO/TS 15530-4), "
                       "or its validation against known truth (--validate)")
    p.add_argument("--task", choices=("sphere", "distance", "plane"), help="the measuring task")
    p.add_argument("--at", nargs="+", type=finite_float, metavar="MM",
                   help="sphere: centre X Y Z; distance: X1 Y1 Z1 X2 Y2 Z2 (the two faces' points); plane: a point "
                        "X Y Z on the flat (mm, machine coordinates as for `ik`)")
    p.add_argument("--normal", nargs=3, type=finite_float, metavar=("NX", "NY", "NZ"), default=(0.0, 0.0, 1.0),
                   help="plane: the flat's outward normal (default 0 0 1)")
    p.add_argument("--approach", nargs=3, type=finite_float, metavar=("DX", "DY", "DZ"), default=None,
                   help="plane: the probing direction (default: against the normal)")
    p.add_argument("--diameter", type=finite_float, metavar="MM", default=None,
                   help="sphere: diameter (default the machine file's reference sphere)")
    p.add_argument("--points", type=int_at_least(1), default=None,
                   help="touches: sphere (default 25, ISO 10360-5's layout; others a hemisphere spiral), plane "
                        "(default 9)")
    p.add_argument("--state", nargs="+", default=["nominal"], metavar="STATE",
                   help="'nominal' (uncalibrated: a Table 1 draw, --values, measured with the nominal geometry) or "
                        "'calibrated FILE' (a machine file written by calibrate --out, with its record FILE's "
                        ".state.json)")
    p.add_argument("--values", choices=("design", "actual"), default="actual",
                   help="nominal state: the Table 1 column of the machine and its knowledge (default actual)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the machine (nominal state), the noise and the MC")
    p.add_argument("--trials", type=int_at_least(2), default=None,
                   help="a fixed number of Monte Carlo trials (default: GUM S1 adaptive, blocks of 10^4; "
                        "--validate: per calibrated machine and task, default 4000)")
    p.add_argument("--digits", type=int_at_least(1), default=2, help="adaptive: significant digits of u (default 2)")
    p.add_argument("--max-trials", type=int_at_least(2), default=None,
                   help="adaptive: at most this many trials (default 10^6; at least two blocks)")
    p.add_argument("--validate", action="store_true",
                   help="the E_n coverage check over --machines machines, its own three tasks (ISO/TS 15530-4 "
                        "validation)")
    p.add_argument("--machines", type=int_at_least(1), default=None, help="--validate: machines (default 200)")
    p.add_argument("--json", action="store_true", help="JSON in SI units")
    p.add_argument("--rrd", metavar="FILE", help="Rerun recording of the task's measurement on the twin")
    add_executor_arguments(p)  # --validate: one task per machine
    p.set_defaults(run=run)


#: options of a single task's statement, not of --validate (which measures its own tasks)
TASK_OPTIONS = ("task", "at", "diameter", "points", "approach", "rrd", "max_trials")
#: options of --validate only
VALIDATE_OPTIONS = ("machines", "workers", "scheduler")


def _check(args):
    """Options and their combinations, before any work (one-line errors naming the option)."""
    given = lambda names: [f"--{k.replace('_', '-')}" for k in names if getattr(args, k) is not None]  # noqa: E731
    if args.validate:
        extra = given(TASK_OPTIONS) + (["--state"] if args.state != ["nominal"] else [])
        if args.normal != (0.0, 0.0, 1.0):
            extra.append("--normal")
        if extra:
            raise UsageError(f"{', '.join(extra)}: not with --validate, which measures its own tasks (the sphere, "
                             "the distance and the plane about the cube's centre), uncalibrated and calibrated")
        return
    extra = given(VALIDATE_OPTIONS)
    if extra:
        raise UsageError(f"{', '.join(extra)}: only with --validate")
    if args.max_trials is not None:
        if args.trials is not None:
            raise UsageError("--max-trials is the adaptive stop's limit: not with --trials")
        from errors.metrology import BLOCK

        if args.max_trials < 2 * BLOCK:
            raise UsageError(f"--max-trials must be at least two blocks of the adaptive stop ({2 * BLOCK}), "
                             f"got {args.max_trials}")
    if args.task is None:
        raise UsageError("--task is required (or --validate)")
    need = 6 if args.task == "distance" else 3
    if args.at is None or len(args.at) != need:
        raise UsageError(f"--at: the {args.task} task needs {need} numbers (mm), got {len(args.at or [])}")
    if args.state[0] == "nominal" and len(args.state) == 1:
        return
    if args.state[0] == "calibrated" and len(args.state) == 2:
        if not Path(args.state[1]).exists():
            raise UsageError(f"--state calibrated: {args.state[1]!r} does not exist")
        return
    raise UsageError(f"--state must be 'nominal' or 'calibrated FILE', got {' '.join(args.state)!r}")


def _machine(args):
    from kinematics import load_geometry
    from sim.metrology import MachineUnderTest, read_record

    if args.state[0] == "calibrated":
        rec = read_record(args.state[1])
        if rec is None:
            raise UsageError(f"--state calibrated: {args.state[1]} has no calibration record "
                             f"(calibrate --out writes one beside the machine file)")
        return MachineUnderTest.from_record(load_geometry(args.state[1]), rec)
    return MachineUnderTest.from_values(load(args), args.values, seed=args.seed)


def _task(args, g):
    from errors.metrology import distance_task, plane_task, sphere_task

    at = [v * 1e-3 for v in args.at]
    if g.artefacts is None:
        from kinematics import ConfigError

        raise ConfigError("artefacts", "the machine file has no [artefacts] section (the tasks' artefacts)")
    if args.task == "sphere":
        d = g.artefacts.sphere_diameter if args.diameter is None else args.diameter * 1e-3
        return sphere_task(at, d, 25 if args.points is None else args.points)
    if args.task == "distance":
        return distance_task(at[:3], at[3:], g.artefacts.gauge_block[1], g.artefacts.gauge_block[2])
    return plane_task(at, args.normal, 9 if args.points is None else args.points, approach=args.approach)


def run(args) -> int:
    _check(args)
    if args.validate:
        return _validate(args)
    with Outputs() as outputs:
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None  # checked before any work
        import numpy as np

        from sim import independent_seeds
        from sim.metrology import task_statement

        machine = _machine(args)
        task = _task(args, machine.nominal)
        bar = Progress("uncertainty")
        meas, unc = task_statement(machine, task, np.random.default_rng(independent_seeds(args.seed, 1, 15304)[0]),
                                   trials=args.trials, n_dig=args.digits, max_trials=args.max_trials or 1_000_000,
                                   progress=bar)
        bar.close()
        out = unc.to_dict()
        out.update({"description": task.describe(), "machine": machine.to_dict(), "knowledge": machine.knowledge.label,
                    "touches": len(meas.touches), "error_on_twin_m": meas.error})
        if rrd:
            from sim.metrology import write_test_rrd

            write_test_rrd(rrd, meas, machine.nominal, kind="task", task=task,
                           summary={**{k: v for k, v in out.items() if isinstance(v, (int, float, str, bool))},
                                    "run_id": outputs.run_id})
        out["run"] = outputs.manifest()  # run id, time, command line, SHA-256 of every file written
    if args.json:
        dump_json(out)
        return 0
    um = 1e6
    print(f"task           {task.describe()}")
    print(f"machine        {machine.label}; knowledge: {machine.knowledge.label}")
    print(f"measured       {unc.measured * 1e3:.6f} mm on the twin ({len(meas.touches)} touches; its true value "
          f"{task.true_value * 1e3:.6f} mm: error {meas.error * um:.4g} um)")
    print(f"estimate       {unc.value * 1e3:.6f} mm (mean error {unc.mean_error * um:.3g} um removed)")
    print(f"uncertainty    u = {unc.u * um:.4g} um, U (k = 2) = {unc.U * um:.4g} um, 95 % interval "
          f"[{unc.interval[0] * 1e3:.6f}, {unc.interval[1] * 1e3:.6f}] mm")
    print(f"Monte Carlo    {unc.trials} trials in {unc.blocks} block(s), "
          + ("fixed" if args.trials else f"adaptive ({unc.n_dig} digits) {'converged' if unc.converged else 'NOT converged'}"))
    if args.rrd:
        print(f"wrote          {args.rrd}")
    return 0


def _validate(args) -> int:
    machines = 200 if args.machines is None else args.machines
    with Outputs() as outputs, make_executor(args) as ex:  # first: its workers fork from this process as it is now
        from sim.metrology import DEFAULT_TRIALS, en_coverage

        g = load(args)
        bar = Progress("E_n coverage (machines)")
        res = en_coverage(g, machines=machines, values=args.values, seed=args.seed,
                          trials=args.trials or DEFAULT_TRIALS, executor=ex if ex.workers > 1 else None, progress=bar)
        bar.close()
        out = res.to_dict()
        out["run"] = outputs.manifest()  # run id, time, command line (no files)
    if args.json:
        dump_json(out)
    else:
        print(f"E_n coverage over {machines} machines (Table 1 {args.values} values, seed {args.seed}), "
              f"{res.wall_seconds:.0f} s on {ex.describe()}; the fraction with |E_n| <= 1 must lie in the 99 % "
              "interval about the probability the U claim (each U's trials within U)")
        for c, d in zip(res.checks, out["en_coverage"]):
            lo, hi = d["u_ratio_interval99"]
            print(f"  {c.task:<9s} {c.state:<11s} fraction {c.fraction_within:.3f} in [{c.interval99[0]:.3f}, "
                  f"{c.interval99[1]:.3f}] (claimed {d['claimed_coverage_mean']:.4f}): "
                  f"{'pass' if c.passed else 'FAIL'}   median U "
                  f"{out['median_U_m'][c.task + '/' + c.state] * 1e6:.3g} um   rms(error / u) {c.u_ratio:.3f} "
                  f"(99 % {lo:.3f}-{hi:.3f})")
        print("PASSED" if res.passed else "FAILED")
    return 0 if res.passed else 1
