"""``tetracmm calibrate``: the paper's calibration (§5.3-5.6) and the full calibration of a seeded machine."""

from __future__ import annotations

from .common import (CLI_MODES, Progress, UsageError, add_executor_arguments, add_sources_argument, dump_json, load,
                     make_executor, seed)
from .outputs import Outputs

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("calibrate", help="calibrate a seeded virtual machine: the paper's procedure "
                       "(§5.3-5.6) and a full-parameter calibration, with their pay-off")
    p.add_argument("--values", choices=("actual", "design"), default="actual",
                   help="Table 1 column the machine's errors are drawn from (default actual)")
    p.add_argument("--machine", choices=("mujoco", "kinematic"), default="mujoco",
                   help="the machine calibrated: the MuJoCo virtual machine (sim.machine) or the kinematic "
                        "stand-in (a perturbed Geometry with Gaussian sensors); default mujoco")
    add_sources_argument(p, "the MuJoCo machine's error sources: Table 1's (default), or all: also the real guides' "
                        "straightness and pitch/yaw, the joints' run-out and the lasers' linearity of the machine "
                        "file's [guides], [joints], [lasers.linearity]")
    p.add_argument("--seed", type=seed, default=0, help="seed of the machine and all noise (default 0)")
    p.add_argument("--poses", type=int, default=60, help="master-CMM poses of the full calibration (default 60)")
    p.add_argument("--repeats", type=int, default=10,
                   help="sensor readings averaged per calibration pose (default 10)")
    p.add_argument("--held-out", type=int, default=200, help="held-out evaluation poses (default 200)")
    p.add_argument("--machines", type=int, default=0, metavar="N",
                   help="also run the pay-off study over N seeded machines (seeds seed..seed+N-1)")
    p.add_argument("--out", metavar="FILE", help="write the fully calibrated machine as TOML (loadable by --config) "
                   "and its calibration record beside it (FILE with suffix .state.json: the 21 parameters, their "
                   "21 x 21 covariance, the sensors' noise and the machine calibrated; read by `uncertainty --state "
                   "calibrated FILE` and `--config FILE acceptance`)")
    p.add_argument("--mode", choices=CLI_MODES, default="encoder",
                   help="measuring mode of the held-out error with sensor noise after the full calibration "
                        "(default encoder; the JSON's rms_after_full_by_mode_m has every mode); fused also "
                        "identifies the geometry from the fused residuals (all six readings noisy, the state per "
                        "pose estimated under the frame's constraints, with the master CMM's tips) and compares "
                        "it with the encoder-mode identification and the self-calibration from the readings "
                        "alone (JSON identified_with, calibrations)")
    p.add_argument("--json", action="store_true", help="JSON in SI units")
    add_executor_arguments(p)
    p.set_defaults(run=run)


def _check(args):
    if args.poses < 4:
        raise UsageError(f"--poses must be >= 4, got {args.poses}")
    if args.repeats < 1:
        raise UsageError(f"--repeats must be >= 1, got {args.repeats}")
    if args.held_out < 1:
        raise UsageError(f"--held-out must be >= 1, got {args.held_out}")
    if args.machines < 0:
        raise UsageError(f"--machines must be >= 0, got {args.machines}")
    if args.sources == "all" and args.machine == "kinematic":
        raise UsageError("--sources all needs --machine mujoco (the kinematic stand-in has no guides, joints or lasers)")


def run(args) -> int:
    import sim.calibration  # noqa: F401  (loaded before local workers are forked)

    _check(args)
    g = load(args)
    # the study's machines run on the executor: made first (local workers fork this process as it is)
    ex = make_executor(args) if args.machines else None
    try:
        return _run(args, g, ex)
    finally:
        if ex is not None:
            ex.close()


def _run(args, g, ex) -> int:
    import numpy as np

    from errors.calibration import GEOMETRY_PARAMETER_NAMES, geometry_vector
    from sim.calibration import KinematicMachine, SimMachine, calibrate_machine, payoff_study
    from sim.metrology import record_path, write_record

    with Outputs() as outputs:
        toml = outputs.file(args.out, "--out") if args.out else None
        record = outputs.file(record_path(args.out), "--out") if args.out else None
        rng = np.random.default_rng(args.seed)
        factory = SimMachine.draw if args.machine == "mujoco" else KinematicMachine.draw
        if args.sources == "all":
            import functools

            from sim import ALL_SOURCES

            factory = functools.partial(SimMachine.draw, sources=ALL_SOURCES)
        machine = factory(g, args.values, rng)
        identification = "fused" if args.mode == "fused" else "encoder"
        rep = calibrate_machine(machine, poses=args.poses, repeats=args.repeats, held_out=args.held_out, rng=rng,
                                identification=identification)
        if toml:
            toml.write_text(rep.full.geometry.to_toml())
            write_record(record, rep.full, machine, values=args.values, seed=args.seed, kind=args.machine,
                         poses=args.poses, repeats=args.repeats, nominal_file=g.source)
        study = None
        if args.machines:
            progress = Progress("calibrate")
            study = payoff_study(g, values=args.values, seeds=range(args.seed, args.seed + args.machines),
                                 poses=args.poses, repeats=args.repeats, held_out=min(args.held_out, 100),
                                 machine_factory=factory, progress=progress,
                                 executor=ex if ex.workers > 1 else None, identification=identification)
            progress.close()
    out = rep.to_dict()
    label = "MuJoCo virtual machine" if args.machine == "mujoco" else "kinematic stand-in"
    out["values"], out["seed"], out["machine"], out["mode"] = args.values, args.seed, label, args.mode
    out["sources"] = args.sources
    if hasattr(machine, "model_error_m"):
        out["model_error_m"] = machine.model_error_m
    if hasattr(machine, "perturbation"):  # systematic and random part of every injected source
        out["perturbation"] = machine.perturbation.to_dict()
    if study is not None:
        out["study"] = study.to_dict()
    if args.json:
        dump_json(out)
        return 0
    um = 1e6
    print(f"machine        {g.name}, values {args.values!r}, seed {args.seed} ({label})")
    if hasattr(machine, "model_error_m"):
        print(f"truth          the best 21-parameter description of the machine (noise-free fit; "
              f"residual {machine.model_error_m * 1e6:.3f} um RMS: effects outside the model)")
    print(f"full calib.    {len(rep.motors)} poses x {args.repeats} readings, condition number "
          f"{rep.full.identifiability.condition_number:.1f}, chi2/dof {rep.full.chi2_per_dof:.3f}, "
          f"fixed: {', '.join(rep.full.identifiability.fixed) or 'none'}")
    print(f"identified by  {rep.full.residuals}")
    print("parameter    truth-nominal   paper-truth +- sigma   full-truth +- sigma   (um, um/m, urad)")
    nominal = geometry_vector(g)
    for k, name in enumerate(GEOMETRY_PARAMETER_NAMES):
        t = rep.truth[k]
        print(f"  {name:<10} {(t - nominal[k]) * um:12.2f}   {(rep.paper.vector[k] - t) * um:10.2f} +- "
              f"{rep.paper.sigma[k] * um:7.2f}   {(rep.full.vector[k] - t) * um:9.3f} +- {rep.full.sigma[k] * um:6.3f}")
    c = out["paper_comparison"]
    _print_paper_comparison(f"paper procedure vs the paper (§5.4, §5.6; sources {args.sources}): sd in um, the "
                            "paper's in brackets", c["path_residual_sd_m"], c["dead_distance_sd_m"], c["paper"])
    print("held-out error |estimate - truth| (systematic: sensor noise off)")
    print(f"  nominal geometry     RMS {rep.rms_before_m * um:8.3f} um   max {rep.max_before_m * um:8.3f} um")
    print(f"  paper procedure      RMS {rep.rms_after_paper_m * um:8.3f} um   max {rep.max_after_paper_m * um:8.3f} um")
    print(f"  full calibration     RMS {rep.rms_after_full_m * um:8.3f} um   max {rep.max_after_full_m * um:8.3f} um"
          f"   (covariance predicts {rep.predicted_full_m * um:.3f} um)")
    print(f"  with sensor noise    RMS {rep.rms_after_full_noisy_m * um:8.3f} um   the sensors' random noise alone "
          f"predicts {rep.rms_noise_floor_m * um:.3f} um (ratio {rep.rms_after_full_noisy_m / rep.rms_noise_floor_m:.3f}); "
          f"the systematic remainder is {rep.rms_after_full_m * um:.3f} um")
    by_mode = rep.rms_after_full_by_mode_m or {}
    if by_mode.get(args.mode) is not None:
        others = ", ".join(f"{m} {v * um:.3f} um" for m, v in by_mode.items() if m != args.mode and v is not None)
        print(f"  {args.mode + ' mode':20s} RMS {by_mode[args.mode] * um:8.3f} um   with sensor noise, the calibrated "
              f"geometry and bore offsets (the other modes: {others})")
    if rep.calibrations:
        print("the same measurements identified three ways: held-out RMS with sensor noise (um); the fused mode's "
              "tips best rigidly moved onto the truth in brackets")
        for key, c in rep.calibrations.items():
            m = c["rms_after_full_by_mode_m"] or {}
            rigid = c["rms_after_full_fused_rigid_m"]
            print(f"  {key:8s} rank {c['rank']}/{c['parameters']}, chi2/dof {c['chi2_per_dof']:.3f}: encoder mode "
                  f"{m.get('encoder', float('nan')) * um:9.3f}, fused mode {m.get('fused', float('nan')) * um:9.4f} "
                  f"({(rigid if rigid is not None else float('nan')) * um:.4f}); fixed: {', '.join(c['fixed']) or 'none'}")
    if study is not None:
        s = out["study"]
        print(f"pay-off over {s['machines']} machines: RMS nominal {s['rms_before_m_median'] * um:.2f} um, paper "
              f"{s['rms_after_paper_m_median'] * um:.2f} um, full {s['rms_after_full_m_median'] * um:.3f} um (medians); "
              f"reduction median {s['reduction_full_vs_nominal_median']:.1f}x, min {s['reduction_full_vs_nominal_min']:.1f}x; "
              f"noisy/floor median {s['noisy_over_floor_median']:.3f}; normalised-error variance "
              f"{s['normalised_variance']:.3f}, chi2 mean {s['chi2_mean']:.2f} ({s['chi2_dof']:g} dof)")
        if s.get("paper_comparison"):
            c = s["paper_comparison"]
            _print_paper_comparison(f"paper procedure over {c['machines']} machines (medians, sd in um; the paper's "
                                    "in brackets)", c["path_residual_sd_m"]["median"],
                                    c["dead_distance_sd_m"]["median"], c["paper"])
    if args.out:
        print(f"calibrated machine written to {args.out}, its record to {record_path(args.out)}")
    return 0


def _print_paper_comparison(header: str, path_sd, dead_sd, paper) -> None:
    """The paper procedure's pivot-path and dead-distance sd per leg beside the paper's (§5.4, §5.6)."""
    um = 1e6
    print(header)
    for k, leg in enumerate("abc"):
        (px, py), (qx, qy) = path_sd[k], paper["path_residual_sd_m"][k]
        print(f"  leg {leg}  pivot path x {px * um:7.2f} ({qx * um:5.1f})  y {py * um:7.2f} ({qy * um:5.1f})  "
              f"dead distance {dead_sd[k] * um:7.2f} ({paper['dead_distance_sd_m'][k] * um:5.1f})")
