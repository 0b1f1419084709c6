"""``tetracmm simulate``: a dynamic run of the MuJoCo virtual machine along a trajectory.

Every step's readings are also tested by the sensor-fault alarm (:func:`errors.fault_statistic`:
the chi^2 of the fused estimate's residual, 3 degrees of freedom, false-alarm rate ``--alpha``)
against the readings' covariance of the run's Table 1 column (the actual values for
``--values none``), the uncalibrated machine's: every Table 1 source random. The same
covariance weights the fused mode's estimate.
"""

from __future__ import annotations

import time

import numpy as np

from .common import CLI_MODES, Progress, UsageError, dump_json, finite_float, load, seed
from .outputs import Outputs

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("simulate", help="drive the MuJoCo virtual machine along a trajectory")
    p.add_argument("--trajectory", choices=("line", "circle", "raster", "points30"), default="line",
                   help="tip path (default line)")
    p.add_argument("--speed", type=finite_float, default=0.01, metavar="M_S",
                   help="tip speed in m/s (default 0.01 = 10 mm/s); moves too short to reach it with their "
                        "velocity ramps are taken slower, and the output says so")
    p.add_argument("--values", choices=("none", "design", "actual"), default="none",
                   help="inject a seeded draw of Table 1's design or actual values (default none)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the error draw and the sensor noise")
    p.add_argument("--mode", choices=CLI_MODES, default="encoder",
                   help="measuring model for the estimate (default encoder)")
    p.add_argument("--alpha", type=finite_float, default=0.01, metavar="P",
                   help="the sensor alarm's false-alarm rate (default 0.01)")
    p.add_argument("--rrd", metavar="FILE", default=None, help="write a Rerun recording of the run")
    p.add_argument("--json", action="store_true", help="JSON in SI units")
    p.set_defaults(run=run)


def run(args) -> int:
    if not args.speed > 0:
        raise UsageError(f"--speed must be > 0 m/s, got {args.speed}")
    if not 0 < args.alpha < 1:
        raise UsageError(f"--alpha must lie in (0, 1), got {args.alpha}")
    from errors import InputModel, ReadingModel, fault_statistic
    from kinematics import PAPER_GAIN_LIMIT, lengths_from_lasers
    from sim import Perturbation, VirtualMachine, build_trajectory, independent_seeds, run_trajectory, write_rrd

    g = load(args)
    with Outputs() as outputs:
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        if rrd:  # a one-off import (~0.5 s) is start-up, not part of the run's wall time
            import rerun  # noqa: F401
        t0 = time.perf_counter()
        draw_seed, noise_seed = independent_seeds(args.seed, 2)  # the draw and the noise: own streams
        pert = Perturbation.none() if args.values == "none" else Perturbation.draw(g, args.values, draw_seed)
        vm = VirtualMachine(g, pert, seed=noise_seed)
        traj = build_trajectory(args.trajectory, g, args.speed, vm.model.opt.timestep)
        progress = Progress(f"simulate {args.trajectory}")
        result = run_trajectory(vm, traj, progress=progress)
        progress.close()
        weights = ReadingModel(InputModel.from_table(g, "actual" if args.values == "none" else args.values))
        cov = weights.weights(g) if args.mode == "fused" else None
        alarm = fault_statistic(g, result.encoders, lengths_from_lasers(g, result.lasers), weights, alpha=args.alpha)
        t_rrd = time.perf_counter()
        if rrd:
            write_rrd(rrd, result, vm, g, mode=args.mode, recording_id=outputs.run_id,
                      metadata={"run_id": outputs.run_id, "command": outputs.command}, covariance=cov, alarm=alarm)
        t_end = time.perf_counter()
    wall = result.wall_seconds + (t_end - t_rrd)
    meas = result.measurement(g, args.mode, cov, strict=False)  # the paper mode has no answer at some level pivots
    est = meas.tip
    err = np.linalg.norm(est - result.tip_true, axis=-1)
    with np.errstate(invalid="ignore"):
        high_gain = meas.gain > PAPER_GAIN_LIMIT
    no_answer = int(np.sum(~meas.ok))
    samples = [{"index": int(k), "time": float(result.times[k]), "motors": result.motors[k],
                "tip_true": result.tip_true[k], "lasers": result.lasers[k],
                "encoders": result.encoders[k], "tip_estimate": est[k],
                "estimation_error_m": float(err[k]), "gain": float(meas.gain[k]),
                "chi2": float(alarm.chi2[k]), "alarm": bool(alarm.alarm[k])} for k in traj.sample_index]
    alarm_covariance = (f"the readings' covariance of Table 1's {weights.inputs.label} values, every source random "
                        "(the uncalibrated machine)")
    out = {
        "run_id": outputs.run_id,
        "trajectory": args.trajectory, "speed_m_s": args.speed, "values": args.values,
        "speed_reached_m_s": traj.max_speed, "speed_capped_segments": traj.capped,
        "segments": len(traj.segment_speeds), "ramp_s": traj.ramp,
        "seed": args.seed, "mode": args.mode,
        "max_constraint_residual_m": float(result.residual.max()),
        "max_estimation_error_m": float(np.nanmax(err)),
        "gain_max": float(np.nanmax(meas.gain)), "gain_limit": PAPER_GAIN_LIMIT,
        "no_answer_steps": no_answer,
        "gain_above_limit_steps": int(high_gain.sum()), "gain_warning": bool(high_gain.any()),
        "steps": result.steps, "sim_seconds": result.sim_seconds, "wall_seconds": wall,
        "wall_seconds_stepping": result.wall_seconds, "wall_seconds_rrd": t_end - t_rrd,
        "wall_seconds_total": t_end - t0, "real_time_factor": result.sim_seconds / wall,
        "alarm_alpha": args.alpha, "alarm_covariance": alarm_covariance, "alarm_dof": 3,
        "alarm_threshold": float(alarm.threshold.max()), "alarm_steps": int(alarm.alarm.sum()),
        "alarm_samples": int(sum(s["alarm"] for s in samples)), "chi2_max": float(alarm.chi2.max()),
        "settings": result.settings, "perturbation": pert.to_dict(), "rrd": args.rrd,
        "samples": samples,
    }
    if args.json:
        dump_json(out)
        return 0
    print(f"trajectory          {args.trajectory} at {args.speed * 1e3:.3g} mm/s, values {args.values} "
          f"(seed {args.seed})")
    if traj.capped:
        print(f"speed               {traj.capped} of {len(traj.segment_speeds)} moves are too short to reach "
              f"{args.speed * 1e3:.3g} mm/s with {traj.ramp:g} s ramps; the fastest reaches "
              f"{traj.max_speed * 1e3:.3g} mm/s")
    print(f"steps               {result.steps} x {result.settings['timestep'] * 1e3:.3g} ms "
          f"({result.settings['integrator']}) = {result.sim_seconds:.2f} s simulated")
    print(f"wall time           {wall:.2f} s ({out['real_time_factor']:.1f}x real time"
          f"{', with logging' if args.rrd else ''})")
    print(f"constraint residual max {result.residual.max() * 1e9:.3f} nm")
    print(f"estimation error    max {np.nanmax(err) * 1e9:.3f} nm, at the {len(samples)} samples max "
          f"{np.nanmax([s['estimation_error_m'] for s in samples]) * 1e9:.3f} nm")
    if no_answer:
        print(f"no answer           {args.mode} mode at {no_answer} of {result.steps} steps (Eq (5) has dz^2 < 0 "
              "there: a pivot level with the reference's)")
    print(f"sensor alarm        {int(alarm.alarm.sum())} of {result.steps} steps (chi2 max {alarm.chi2.max():.3g}, "
          f"threshold {alarm.threshold.max():.3g} at false-alarm rate {args.alpha:g}; {alarm_covariance})")
    if high_gain.any():
        print(f"warning             {args.mode}-mode gain up to {np.nanmax(meas.gain):.3g} at {int(high_gain.sum())} of "
              f"{result.steps} steps (above {PAPER_GAIN_LIMIT:g}): a 1 nm length error can move the estimate "
              f"by more than {PAPER_GAIN_LIMIT:g} nm there")
    if args.rrd:
        print(f"recording           {args.rrd}")
    return 0
