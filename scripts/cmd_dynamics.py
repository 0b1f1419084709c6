"""``tetracmm dynamics``: the moving machine (issue 11): its modes, settling and reversal error.

The dynamic twin is the MuJoCo machine with the machine file's ``[dynamics]`` (servo, runner
friction, integration: ``sim.ModelSettings.from_geometry``), its frame rigid by default (``--frame``
below); the frame's own vibrations are also reported from the closed-form model (the hub on the
tripod's springs, ``errors.tripod_modes``) beside the twin's servo-held modes.

- ``modes``     the twin's oscillating modes at a pose (``sim.linear_modes``) and the elastic
                frame's (closed form); ``--map``: the first frequency of both at the 30 points;
                ``--png`` the frequencies (and the map), ``--rrd`` the mode shapes animated
- ``settle``    point-to-point moves along x with sin^2 velocity ramps at a stated acceleration;
                the time after the move until the tip stays within 1 um and 0.1 um
- ``reversal``  each measuring point (or ``--at`` one) approached from +- along each axis: the
                reversal error from the runners' and joints' friction (and with ``--backlash`` the
                drives' gaps), twin and closed form (``errors.servo_friction_reversal``,
                ``errors.backlash_reversal``); ``--rrd`` the first point's two approaches along x
- ``speed``     a short line and an arc scanned at 0.1 .. 100 mm/s on the elastic frame: the tip
                error of the estimate and its dynamic part (``sim.dynamic_error``)
- ``envelope``  the speed and acceleration limits within which the dynamic error stays below a
                fraction of the static AM sigma, for the design and actual tables, and the wait
                after a move

``--frame elastic`` (``modes``, ``settle``; the default of ``speed`` and ``envelope``): the twin
with the elastic frame (its hinges' springs following the runners, ``sim.FrameSprings``); its
modes are checked against ``errors.coupled_modes``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from .common import Progress, UsageError, dump_json, finite_float, int_at_least, load, mm
from .outputs import Outputs

__all__ = ["register", "STUDIES"]

STUDIES = ("modes", "settle", "reversal", "speed", "envelope")
FRAMES = ("rigid", "elastic")
#: the speed study's modes: the paper mode's Eq (5) is ill-conditioned about home (its dynamic part does
#: not converge in the step); the fused mode needs the readings' covariance
SPEED_MODES = ("encoder", "mechanism")
DEFAULT_SPEEDS_MM_S = tuple(float(v) for v in np.round(np.logspace(-1, 2, 7), 4))
THRESHOLDS_M = (1e-6, 1e-7)
# m/s, s: slow enough (with sim.REVERSAL_RAMP's gentle stop) that the loops' lag is well below the friction's
REVERSAL_SPEED, REVERSAL_DWELL = 5e-4, 0.2


def register(sub) -> None:
    p = sub.add_parser("dynamics", help="the moving machine: modes, settling after a move, reversal error")
    studies = p.add_subparsers(dest="study", metavar="STUDY", parser_class=type(p))
    studies.required = True
    m = studies.add_parser("modes", help="natural frequencies, damping ratios and mode shapes at a pose")
    m.add_argument("--at", type=finite_float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="tip position in mm (default: home)")
    m.add_argument("--map", action="store_true",
                   help="the first frequency at the 30 measuring points and over the xy plane at the home height")
    m.add_argument("--map-pitch-mm", type=finite_float, default=20.0, metavar="MM",
                   help="grid pitch of the workspace map in mm (default 20; with --map)")
    m.add_argument("--png", metavar="FILE", help="write the frequencies (and, with --map, the map)")
    m.add_argument("--rrd", metavar="FILE", help="write a Rerun recording of the mode shapes, animated")
    m.add_argument("--json", action="store_true", help="JSON in SI units")
    m.set_defaults(run=run_modes)
    s = studies.add_parser("settle", help="settle time after point-to-point moves")
    s.add_argument("--moves", type=finite_float, nargs="+", default=[1.0, 10.0, 50.0], metavar="MM",
                   help="move lengths in mm along x, centred on home (default 1 10 50)")
    s.add_argument("--accel", type=finite_float, default=0.5, metavar="M_S2",
                   help="peak acceleration of the sin^2 velocity ramps in m/s^2 (default 0.5)")
    s.add_argument("--speed", type=finite_float, default=0.05, metavar="M_S",
                   help="cruise speed in m/s (default 0.05); a short move is taken slower")
    s.add_argument("--dwell", type=finite_float, default=0.5, metavar="S",
                   help="time simulated after the move in s (default 0.5)")
    s.add_argument("--timestep", type=finite_float, default=None, metavar="S",
                   help="the twin's timestep in s (default the machine file's)")
    s.add_argument("--integrator", choices=("RK4", "Euler"), default="RK4",
                   help="RK4 (default): the 0.1 um settle time converges in the step (halving it: < 1 %%); "
                        "with Euler its first-order tracking error (~0.2 um) is the residual's size")
    s.add_argument("--png", metavar="FILE", help="write the settle time against the move length")
    s.add_argument("--rrd", metavar="FILE", help="write a Rerun recording of the last move (settle instants as events)")
    s.add_argument("--json", action="store_true", help="JSON in SI units")
    s.set_defaults(run=run_settle)
    r = studies.add_parser("reversal", help="reversal (hysteresis) error from friction and backlash at the "
                                            "measuring points")
    where = r.add_mutually_exclusive_group()
    where.add_argument("--points", type=int_at_least(1), default=30, metavar="N",
                       help="the first N of the 30 measuring points (default 30)")
    where.add_argument("--at", type=finite_float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                       help="one tip position in mm instead of the measuring points")
    r.add_argument("--approach", type=finite_float, default=0.2, metavar="MM",
                   help="approach distance in mm (default 0.2)")
    r.add_argument("--ramp", type=finite_float, default=None, metavar="S",
                   help="the approach's sin^2 ramps in s (default sim.REVERSAL_RAMP, 0.4)")
    r.add_argument("--backlash", action="store_true",
                   help="each drive's lost motion ([dynamics.backlash] of the machine file) in the twin and the "
                        "closed form")
    r.add_argument("--no-gravity", action="store_true",
                   help="the drives unloaded (a counterbalanced machine): with --backlash the gaps show")
    r.add_argument("--feedforward", choices=("model", "servo"), default="model",
                   help="model (default): the mechanism's inertia and damping reflected onto the motors; servo: "
                        "the loops' scalar mass (its lag at the stop shows in the reversal)")
    r.add_argument("--png", metavar="FILE", help="write the reversal error per point and axis")
    r.add_argument("--rrd", metavar="FILE",
                   help="write a Rerun recording of the first point's approaches along x (commanded vs actual "
                        "motors, the two end points)")
    r.add_argument("--json", action="store_true", help="JSON in SI units")
    r.set_defaults(run=run_reversal)
    for study in (m, s):
        study.add_argument("--frame", choices=FRAMES, default="rigid",
                           help="the twin's frame: rigid (default) or elastic (the legs bend, sim.FrameSprings)")
    sp, en = _register_speed(studies)
    for study in (m, s, r, sp, en):  # the machine file after the study too (scripts.cli adds it after "dynamics")
        study.add_argument("--config", metavar="FILE", default=argparse.SUPPRESS,
                           help="machine file (default: models/machine.toml, the nominal machine)")


def _print_outputs(args) -> None:
    """The text output's last lines: the files a study wrote (``--png``, ``--rrd``)."""
    for name, path in (("figure", args.png), ("recording", args.rrd)):
        if path:
            print(f"{name} {path}")


def _twin(g, frame="rigid", **overrides):
    from sim import ModelSettings, VirtualMachine

    settings = ModelSettings.from_geometry(g, **overrides)
    return settings, VirtualMachine(g, settings=settings, frame=frame)


def _frame_modes(g, poses):
    from errors import FrameModel, tripod_modes

    frame = FrameModel.from_geometry(g, bearings=False, gravity=(0.0, 0.0, -9.81))
    return tripod_modes(frame, poses)


def run_modes(args) -> int:
    if not 1.0 <= args.map_pitch_mm <= 50.0:
        raise UsageError(f"--map-pitch-mm must be in 1..50 mm, got {args.map_pitch_mm}")
    if args.rrd and args.frame == "elastic":
        raise UsageError("--rrd draws the modes of the servo-held rigid mechanism (its pivots move as the tip's shape "
                         "through the motors' Jacobian); the elastic twin's modes bend the legs with the motors "
                         "nearly held: use --frame rigid for the recording")
    g = load(args)
    with Outputs() as outputs:
        png = outputs.file(args.png, "--png") if args.png else None
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        out, pose, frame = _modes(args, g)
        if png is not None:
            from .figures_dynamics import modes_figure

            modes_figure(out, png)
        if rrd is not None:
            _modes_rrd(rrd, g, out, pose, frame, outputs)
    if args.json:
        dump_json(out)
        return 0
    twin = out
    tip = np.array(out["tip_m"])
    print(f"machine          {g.name}, tip {mm(tip, 2)} mm")
    print(f"twin (servo-held {args.frame} frame):")
    for f, zeta, shape in zip(twin["frequencies_hz"], twin["damping_ratios"], twin["mode_shapes"]):
        print(f"  {f:9.3f} Hz  zeta {zeta:.4f}  tip along {np.round(shape, 3).tolist()}")
    print(f"  ({twin['dropped_eigenvalues']} non-oscillating eigenvalues dropped: the soft loops')")
    print("elastic frame on the tripod (closed form, motors held):")
    print("  " + ", ".join(f"{f:.2f}" for f in out["frame"]["frequencies_hz"]) + " Hz")
    if "coupled" in out:
        c = out["coupled"]
        for legs in ("ritz", "hinge"):
            worst = max(abs(x) for x in c[legs]["relative_difference"][:3]) * 100
            print(f"coupled closed form ({c[legs]['model']}): "
                  + ", ".join(f"{f:.2f}" for f in c[legs]["frequencies_hz"])
                  + f" Hz; lowest three vs the twin {worst:.2f} %")
    if args.map:
        print(f"first frequency over the 30 points: twin {min(out['map']['twin_first_hz']):.2f} .. "
              f"{max(out['map']['twin_first_hz']):.2f} Hz, frame {min(out['map']['frame_first_hz']):.2f} .. "
              f"{max(out['map']['frame_first_hz']):.2f} Hz")
        grid = [f for f in out["map"]["grid"]["twin_first_hz"] if f is not None]
        print(f"first frequency over the xy plane at the home height ({len(grid)} reachable grid points, pitch "
              f"{args.map_pitch_mm:g} mm): twin {min(grid):.2f} .. {max(grid):.2f} Hz")
    _print_outputs(args)
    return 0


#: the mode shapes' amplitude in the recording (m of tip motion)
MODE_AMPLITUDE_M = 0.01


def _modes_rrd(path, g, out, pose, frame, outputs) -> None:
    """The twin's modes (tip and pivots: the motors move, dz = J^-1 dtip) and the elastic frame's
    first three (motors held) animated."""
    import kinematics as kin
    from sim import write_modes_rrd

    jt = kin.motor_jacobian(g, pose)
    modes = []
    for k, (f, shape) in enumerate(zip(out["frequencies_hz"], out["mode_shapes"])):
        dz = np.linalg.solve(jt, np.asarray(shape, float))
        modes.append((f"twin_{k + 1}", f, np.asarray(shape, float), dz[:, None] * g.motor_direction))
    for k in range(3):
        t = frame.shapes[:3, k]
        n = np.linalg.norm(t)
        modes.append((f"frame_{k + 1}", float(frame.frequencies[k]), t / n if n > 0 else t, None))
    write_modes_rrd(path, pose.tip, pose.pivots, modes, magnification=MODE_AMPLITUDE_M,
                    recording_id=outputs.run_id,
                    metadata={"run_id": outputs.run_id, "command": outputs.command, "study": "dynamics modes",
                              "frequencies_hz": out["frequencies_hz"],
                              "frame_frequencies_hz": out["frame"]["frequencies_hz"]})


def _first_frequency_grid(g, vm, pitch) -> dict:
    """The twin's first natural frequency over the workspace map's grid at the home height
    (``scripts.common.home_plane_grid``; null where a grid point is out of reach)."""
    from sim import linear_modes

    from .common import home_plane_grid

    tips, z, ok, xs, ys = home_plane_grid(g, pitch)
    first = [float(linear_modes(vm, zk).frequencies_hz[0]) if good else None for zk, good in zip(z, ok)]
    return {"pitch_m": pitch, "z_m": float(tips[0, 2]), "x_m": xs.tolist(), "y_m": ys.tolist(),
            "twin_first_hz": first, "order": "x-major: index i * len(y_m) + j is (x_m[i], y_m[j])"}


def _modes(args, g):
    import kinematics as kin
    from sim import linear_modes

    tip = kin.home_pose(g).tip if args.at is None else np.asarray(args.at, float) * 1e-3
    z = kin.inverse(g, tip)
    settings, vm = _twin(g, args.frame)
    twin = linear_modes(vm, z)
    pose = kin.forward(g, z)
    frame = _frame_modes(g, pose)
    out = {"tip_m": tip.tolist(), **twin.to_dict(), "frame_setting": args.frame,
           "twin_model": (f"{args.frame} frame held by the motors' loops ([dynamics.servo]); Coulomb friction not "
                          "linearised"),
           "frame": {"frequencies_hz": frame.frequencies[:6].tolist(),
                     "mode_shapes": np.swapaxes(frame.shapes, -1, -2)[:6].tolist(),
                     "damping_ratio_assumed": g.physics.structural_damping_ratio,
                     "model": "closed form: the hub on the tripod's springs, the legs' mass in their static "
                              "deflection shapes (errors.tripod_modes); motors held"}}
    if args.map:
        pts = kin.measuring_points(g)
        zs = kin.inverse(g, pts)
        first = np.array([linear_modes(vm, zk).frequencies_hz[0] for zk in zs])
        frame_first = _frame_modes(g, kin.forward(g, zs)).frequencies[:, 0]
        out["map"] = {"tips_m": pts.tolist(), "twin_first_hz": first.tolist(), "frame_first_hz": frame_first.tolist(),
                      "grid": _first_frequency_grid(g, vm, args.map_pitch_mm * 1e-3)}
    if args.frame == "elastic":
        zs = kin.inverse(g, kin.measuring_points(g)) if args.map else None
        out["coupled"] = _coupled(g, settings, vm, pose, twin, zs)
    return out, pose, frame


def run_settle(args) -> int:
    for name in ("accel", "speed", "dwell") + (("timestep",) if args.timestep is not None else ()):
        if not getattr(args, name) > 0:
            raise UsageError(f"--{name} must be > 0, got {getattr(args, name)}")
    if any(not x > 0 for x in args.moves):
        raise UsageError(f"--moves must be > 0 mm, got {args.moves}")
    g = load(args)
    with Outputs() as outputs:
        png = outputs.file(args.png, "--png") if args.png else None
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        out, last = _settle(args, g)
        if rrd is not None:
            from sim import write_rrd

            run, vm, events = last
            write_rrd(rrd, run, vm, g, recording_id=outputs.run_id, events=events,
                      metadata={"run_id": outputs.run_id, "command": outputs.command, "study": "dynamics settle"})
        if png is not None:
            from .figures_dynamics import settle_figure

            settle_figure(out, png)
    if args.json:
        dump_json(out)
        return 0
    print(f"machine {g.name}: moves along x through home, sin^2 ramps at {args.accel:g} m/s^2 "
          f"({out['integrator']}, {out['timestep_s'] * 1e3:g} ms steps)")
    for r in out["moves"]:
        t = r["settle_time_s"]
        print(f"  {r['move_m'] * 1e3:7.2f} mm at {r['speed_m_s'] * 1e3:.1f} mm/s: settle "
              f"{t['1e-06'] * 1e3:.1f} ms (1 um), {t['1e-07'] * 1e3:.1f} ms (0.1 um); "
              f"rests {r['final_offset_m'] * 1e6:.3f} um from the target")
    _print_outputs(args)
    return 0


def _settle(args, g) -> dict:
    import kinematics as kin
    from sim import move_trajectory, run_trajectory, settle_time

    overrides = {"integrator": args.integrator} | ({} if args.timestep is None else {"timestep": args.timestep})
    settings, vm = _twin(g, args.frame, **overrides)
    home = kin.home_pose(g).tip
    rows = []
    for length_mm in args.moves:
        length = length_mm * 1e-3
        a, b = home - [length / 2, 0, 0], home + [length / 2, 0, 0]
        kin.inverse(g, np.stack([a, b]))  # a move outside the workspace: OutOfWorkspace
        # a sin^2 ramp to speed v over T has the peak acceleration pi v / (2 T)
        v = min(args.speed, math.sqrt(2 * args.accel * length / math.pi))
        ramp = math.pi * v / (2 * args.accel)
        tr = move_trajectory(g, a, b, v, settings.timestep, ramp=ramp, dwell=args.dwell)
        run = run_trajectory(vm, tr, noise=False)
        end = len(tr.times) - int(round(args.dwell / settings.timestep)) - 1
        # the plan's exact end: the move's first sample (the start, after the hold) + length / v + ramp
        total = length / v + ramp
        first = end - math.floor((total + 1e-12) / settings.timestep)  # the plan's samples k dt <= total
        end_time = tr.times[first] + total
        times = {f"{t:g}": settle_time(run.times, run.tip_true, end, t, end_time=end_time) for t in THRESHOLDS_M}
        def at(instant):  # the first sample at or after an instant (the samples are k dt)
            return min(len(tr.times) - 1, math.ceil(instant / settings.timestep - 1e-9))

        events = [(at(end_time), f"move of {length_mm:g} mm ends")]
        events += [(at(end_time + st), f"settled within {float(t) * 1e6:g} um")
                   for t, st in times.items() if math.isfinite(st)]
        last = (run, vm, events)
        rows.append({"move_m": length, "speed_m_s": v, "ramp_s": ramp, "peak_acceleration_m_s2": args.accel,
                     "move_end_s": end_time, "settle_time_s": times,
                     "final_offset_m": float(np.linalg.norm(run.tip_true[-1] - b))})
    return {"thresholds_m": list(THRESHOLDS_M), "moves": rows, "dwell_s": args.dwell,
            "timestep_s": settings.timestep, "integrator": settings.integrator, "frame": args.frame}, last


def run_reversal(args) -> int:
    if not args.approach > 0:
        raise UsageError(f"--approach must be > 0 mm, got {args.approach}")
    if args.ramp is not None and not args.ramp > 0:
        raise UsageError(f"--ramp must be > 0 s, got {args.ramp}")
    if args.at is None and args.points > 30:
        raise UsageError(f"--points must be between 1 and 30, got {args.points}")
    g = load(args)
    with Outputs() as outputs:
        png = outputs.file(args.png, "--png") if args.png else None
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        out, first = _reversal(args, g, record=rrd is not None)
        if png is not None:
            from .figures_dynamics import reversal_figure

            reversal_figure(out, png)
        if rrd is not None:
            from sim import write_reversal_rrd

            runs, point, stop_index = first
            write_reversal_rrd(rrd, runs, point, stop_index, recording_id=outputs.run_id,
                               metadata={"run_id": outputs.run_id, "command": outputs.command,
                                         "study": "dynamics reversal", "axis": "x",
                                         "reversal_m": out["reversal_vector_m"][0][0]})
    if args.json:
        dump_json(out)
        return 0
    norm, rest = (np.array(out[k]) for k in ("reversal_error_m", "reversal_after_dwell_m"))
    cf = np.array(out["closed_form_m"], float)
    diff = np.array(out["closed_form_difference"], float)[:, :2]
    print(f"machine {g.name}: reversal error at {len(norm)} points, approach {args.approach:g} mm at "
          f"{REVERSAL_SPEED * 1e3:g} mm/s, {out['ramp_s']:g} s ramps, {out['feedforward']} feedforward"
          + (", backlash " + f"{out['backlash_gap_m'] * 1e6:g} um" if args.backlash else "")
          + (", no gravity" if args.no_gravity else ""))
    print(f"  twin at the stop {norm.min() * 1e6:.3f} .. {norm.max() * 1e6:.3f} um, closed form "
          f"{np.nanmin(cf) * 1e6:.3f} .. {np.nanmax(cf) * 1e6:.3f} um; after {REVERSAL_DWELL:g} s at rest "
          f"{rest.min() * 1e6:.3f} .. {rest.max() * 1e6:.3f} um")
    ok = diff[np.isfinite(diff)]
    missing = diff.size - ok.size
    if ok.size:
        print(f"  twin vs closed form along x, y: median {np.median(ok) * 100:.2f} %, worst {ok.max() * 100:.2f} %, "
              f"{int(np.sum(ok > 0.05))} of {ok.size} above 5 %" + (f" ({missing} without a closed form)" if missing else ""))
    else:
        print(f"  no closed form along x, y ({missing} cases: the unloaded carriages may end inside their gaps)")
    _print_outputs(args)
    return 0


def _reversal(args, g, record: bool = False):
    import kinematics as kin
    from errors import backlash_reversal, servo_friction_reversal
    from sim import (REVERSAL_RAMP, ModelSettings, Perturbation, VirtualMachine, inject, mechanism_inertia, reversal,
                     static_load)

    overrides = {"gravity": 0.0} if args.no_gravity else {}
    settings = ModelSettings.from_geometry(g, **overrides)
    gap = g.dynamics.backlash_gap if args.backlash else 0.0
    perturbation = (Perturbation.of(*(inject("em", leg, gap=gap) for leg in "abc")) if gap > 0
                    else Perturbation.none())
    vm = VirtualMachine(g, perturbation, settings=settings)
    pts = kin.measuring_points(g)[:args.points] if args.at is None else np.asarray([args.at], float) * 1e-3
    zs = kin.inverse(g, pts)  # a point outside the workspace: OutOfWorkspace, before any run
    ramp = REVERSAL_RAMP if args.ramp is None else args.ramp
    model_ff = args.feedforward == "model"
    d = args.approach * 1e-3
    stop = np.zeros((len(pts), 3, 3))
    rest = np.zeros((len(pts), 3, 3))
    model = np.zeros((len(pts), 3, 3))
    first = None
    progress = Progress("dynamics reversal")
    for i, (p, z) in enumerate(zip(pts, zs)):
        pose = kin.forward(g, z)
        mass, _ = mechanism_inertia(vm, z)  # leaves vm at rest at z
        tau = static_load(vm)
        for axis in range(3):
            e = np.eye(3)[axis]
            runs = [] if (record and i == 0 and axis == 0) else None
            stop[i, axis], rest[i, axis] = reversal(vm, p, e, d, speed=REVERSAL_SPEED, ramp=ramp, dwell=REVERSAL_DWELL,
                                                    model_feedforward=model_ff, runs=runs)
            if runs is not None:
                first = (runs, p, len(runs[0].times) - int(round(REVERSAL_DWELL / settings.timestep)) - 1)
            model[i, axis] = servo_friction_reversal(g, pose, e, settings.runner_frictionloss, settings.motor_kp,
                                                     joint_coulomb=settings.frame_frictionloss)
            if gap > 0:  # the stop's largest inertial load on each drive: M dz/ds pi v / (2 ramp)
                dz = np.linalg.solve(kin.motor_jacobian(g, pose), e)
                m_a = np.abs(mass @ (dz * vm.slide_positions(np.ones(3)))) * np.pi * REVERSAL_SPEED / (2 * ramp)
                model[i, axis] += backlash_reversal(g, pose, e, gap, tau, settings.runner_frictionloss,
                                                    joint_coulomb=settings.frame_frictionloss, inertial_load=m_a)
        progress(i + 1, len(pts))
    progress.close()
    norm = np.linalg.norm(stop, axis=-1)
    cf = np.linalg.norm(model, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        diff = np.where(cf > 0, np.linalg.norm(stop - model, axis=-1) / cf, np.nan)
    cf = np.where(np.isfinite(cf), cf, np.nan)
    return {"points_m": pts.tolist(), "axes": ["x", "y", "z"], "reversal_error_m": norm.tolist(),
            "reversal_vector_m": stop.tolist(), "reversal_after_dwell_m": np.linalg.norm(rest, axis=-1).tolist(),
            "closed_form_m": [[None if not np.isfinite(x) else float(x) for x in row] for row in cf],
            "closed_form_vector_m": [[None if not np.all(np.isfinite(v)) else v.tolist() for v in row] for row in model],
            "closed_form_difference": [[None if not np.isfinite(x) else float(x) for x in row] for row in diff],
            "approach_m": d, "speed_m_s": REVERSAL_SPEED, "ramp_s": ramp, "dwell_s": REVERSAL_DWELL,
            "feedforward": args.feedforward, "backlash_gap_m": gap, "gravity": not args.no_gravity,
            "solver_tolerance": settings.solver_tolerance,
            "model": "the runners' and the spherical joints' Coulomb friction over the servo stiffness when the "
                     "motion stops (errors.servo_friction_reversal), plus each drive's gap on the side its "
                     "motor pushes the carriage to (errors.backlash_reversal); rigid frame (the frame's "
                     "compliance is not in the twin); after the dwell MuJoCo's soft friction has crept; "
                     "closed_form_difference: |twin - closed form| / |closed form| (null where the closed "
                     "form is 0: along z no leg slides and the frame does not turn; and null with the closed "
                     "form where an unloaded drive's push is below twice the stop's inertial load: its "
                     "carriage may end inside its gap)"}, first


# ---- the elastic twin: its coupled modes, the speed study, the envelope ------------------------------

def _coupled(g, settings, vm, pose, twin, map_motors=None) -> dict:
    """The elastic twin's modes against the coupled closed forms (``sim.coupled_closed_form``: the
    frame on the servo-held motors with the twin's masses and inertias): the legs as Ritz beams
    (the independent model) and as the twin's hinged bars."""
    import kinematics as kin
    from sim import coupled_closed_form

    out = {}
    f = twin.frequencies_hz[:6]
    for legs, text in (("ritz", "legs as Ritz beams"), ("hinge", "legs as the twin's hinged bars")):
        c = coupled_closed_form(vm, settings, pose, legs)
        out[legs] = {"model": text, "frequencies_hz": c.frequencies[:6].tolist(),
                     "damping_ratios": c.damping_ratios[:6].tolist(),
                     "relative_difference": (c.frequencies[:len(f)] / f[:len(c.frequencies)] - 1).tolist()}
    if map_motors is not None:
        out["map_ritz_first_hz"] = [float(coupled_closed_form(vm, settings, kin.forward(g, z), "ritz").frequencies[0])
                                    for z in map_motors]
    return out


def _register_speed(studies):
    sp = studies.add_parser("speed", help="dynamic error of a scanned line and arc against the speed (elastic frame)")
    sp.add_argument("--speeds", type=finite_float, nargs="+", default=list(DEFAULT_SPEEDS_MM_S), metavar="MM_S",
                    help="scan speeds in mm/s (default 7 log-spaced, 0.1 .. 100)")
    _scan_arguments(sp)
    sp.add_argument("--png", metavar="FILE", help="write the dynamic error against the speed")
    sp.add_argument("--rrd", metavar="FILE", help="write a Rerun recording of the fastest line (the vibrating frame)")
    sp.add_argument("--json", action="store_true", help="JSON in SI units")
    sp.set_defaults(run=run_speed)
    en = studies.add_parser("envelope", help="the speed and acceleration limits of a dynamic error below a fraction "
                                             "of the static AM sigma (design and actual tables)")
    en.add_argument("--fraction", type=finite_float, default=0.1,
                    help="the dynamic error's limit as a fraction of the AM sigma (default 0.1)")
    en.add_argument("--speeds", type=finite_float, nargs="+", default=list(DEFAULT_SPEEDS_MM_S), metavar="MM_S",
                    help="scan speeds in mm/s (default 7 log-spaced, 0.1 .. 100)")
    en.add_argument("--accels", type=finite_float, nargs="+", default=[0.001, 0.01, 0.1, 1.0], metavar="M_S2",
                    help="peak accelerations of the moves in m/s^2 (default 0.001 0.01 0.1 1)")
    en.add_argument("--move-accel", type=finite_float, default=0.5, metavar="M_S2",
                    help="the move after which the wait is measured: 10 mm along x at this peak acceleration "
                         "(default 0.5, as dynamics settle) and 50 mm/s")
    _scan_arguments(en)
    en.add_argument("--png", metavar="FILE", help="write the dynamic error against speed and acceleration, the limits")
    en.add_argument("--rrd", metavar="FILE", help="write a Rerun recording of the move the wait is measured after")
    en.add_argument("--json", action="store_true", help="JSON in SI units")
    en.set_defaults(run=run_envelope)
    return sp, en


def _scan_arguments(p) -> None:
    from sim import SCANS

    p.add_argument("--trajectories", nargs="+", choices=SCANS, default=list(SCANS), help="default: line circle")
    p.add_argument("--duration", type=finite_float, default=0.2, metavar="S",
                   help="time at speed of each scan in s (default 0.2; the paths are speed x (duration + ramp) long)")
    p.add_argument("--accel", type=finite_float, default=0.5, metavar="M_S2",
                   help="peak acceleration of the scans' sin^2 ramps in m/s^2 (default 0.5; ramps at least 50 ms)")
    p.add_argument("--radius", type=finite_float, default=10.0, metavar="MM", help="the arc's radius (default 10 mm)")
    p.add_argument("--mode", choices=SPEED_MODES, default="encoder",
                   help="the measuring mode (default encoder; the paper mode's Eq (5) is ill-conditioned about home)")
    p.add_argument("--frame", choices=FRAMES, default="elastic", help="the twin's frame (default elastic)")
    p.add_argument("--timestep", type=finite_float, default=None, metavar="S",
                   help="the twin's timestep in s (default the machine file's; RK4: halving it changes the "
                        "figures by < 1 %%)")


def _check_scan(args) -> None:
    names = ["accel", "duration", "radius"] + (["timestep"] if args.timestep is not None else [])
    names += ["fraction", "move_accel"] if hasattr(args, "fraction") else []
    for name in names:
        if not getattr(args, name) > 0:
            raise UsageError(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    for name in ("speeds", "accels"):
        values = getattr(args, name, None)
        if values is not None and any(not v > 0 for v in values):
            raise UsageError(f"--{name} must be > 0, got {values}")


class _MujocoWarningsAsErrors:
    """MuJoCo prints its warnings (an unstable simulation, ...) to stderr itself; a dynamic run
    raises them as ``sim.SimulationWarning`` (one line, exit 2): the printout is silenced here."""

    def __enter__(self):
        import mujoco

        self.saved = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda message: None)

    def __exit__(self, *exc):
        import mujoco

        mujoco.set_mju_user_warning(self.saved)


def _speed_settings(args, g):
    overrides = {"integrator": "RK4"} | ({} if args.timestep is None else {"timestep": args.timestep})
    return _twin(g, args.frame, **overrides)


def run_speed(args) -> int:
    from sim import scan_errors

    _check_scan(args)
    g = load(args)
    speeds = sorted(v * 1e-3 for v in args.speeds)
    with Outputs() as outputs:
        png = outputs.file(args.png, "--png") if args.png else None
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        settings, vm = _speed_settings(args, g)
        progress = Progress("dynamics speed")
        with _MujocoWarningsAsErrors():
            rows, runs = scan_errors(vm, args.trajectories, speeds, duration=args.duration, accel=args.accel,
                                     radius=args.radius * 1e-3, mode=args.mode, progress=progress)
        progress.close()
        out = {"speeds_m_s": speeds, "trajectories": rows, "mode": args.mode, "frame": args.frame,
               "integrator": settings.integrator, "timestep_s": settings.timestep, "duration_s": args.duration,
               "radius_m": args.radius * 1e-3, "ramp_peak_acceleration_m_s2": args.accel,
               "definition": "dynamic error: the estimate's error against the truth minus the quasi-static machine's "
                             "at the motor positions the encoders read (sim.dynamic_error); deflection: the true tip "
                             "minus the quasi-static tip there"}
        if rrd is not None:
            from sim import write_rrd

            kind = args.trajectories[0]
            write_rrd(rrd, runs[kind, speeds[-1]], vm, g, mode=args.mode, recording_id=outputs.run_id,
                      metadata={"run_id": outputs.run_id, "command": outputs.command, "study": "dynamics speed"})
        if png is not None:
            from .figures_dynamics import speed_figure

            speed_figure(out, png)
    if args.json:
        dump_json(out)
        return 0
    print(f"machine {g.name}: {args.frame} frame, {args.mode} mode, {settings.integrator} at "
          f"{settings.timestep * 1e3:g} ms; scans of {args.duration:g} s at speed")
    for kind, r in rows.items():
        print(f"  {kind}:")
        for k, v in enumerate(speeds):
            print(f"    {v * 1e3:8.3f} mm/s: dynamic error max {r['max_dynamic_error_m'][k] * 1e9:9.3f} nm, rms "
                  f"{r['rms_dynamic_error_m'][k] * 1e9:9.3f} nm (cruise max "
                  f"{r['cruise_max_dynamic_error_m'][k] * 1e9:9.3f}"
                  f" nm); tip error max {r['max_tip_error_m'][k] * 1e9:9.3f} nm; deflection max "
                  f"{r['max_deflection_m'][k] * 1e6:.3f} um")
    _print_outputs(args)
    return 0


def run_envelope(args) -> int:
    _check_scan(args)
    g = load(args)
    with Outputs() as outputs:
        png = outputs.file(args.png, "--png") if args.png else None
        rrd = outputs.file(args.rrd, "--rrd") if args.rrd else None
        out, (run, vm, events) = _envelope(args, g)
        if rrd is not None:
            from sim import write_rrd

            write_rrd(rrd, run, vm, g, mode=args.mode, recording_id=outputs.run_id, events=events,
                      metadata={"run_id": outputs.run_id, "command": outputs.command, "study": "dynamics envelope"})
        if png is not None:
            from .figures_dynamics import envelope_figure

            envelope_figure(out, png)
    tables = out["tables"]
    if args.json:
        dump_json(out)
        return 0
    print(f"machine {g.name}: {args.frame} frame, {args.mode} mode; dynamic error below {args.fraction:g} x the "
          "AM sigma")
    words = {"above": ">=", "below": "<", "at": "<="}
    for t, r in tables.items():
        wait = r["wait_after_move_s"]
        print(f"  {t:6s} (sigma {r['am_sigma_m'] * 1e9:.1f} nm, limit {r['threshold_m'] * 1e9:.2f} nm): scan at "
              f"{words[r['speed_limit_bound']]} {r['speed_limit_m_s'] * 1e3:.3g} mm/s, accelerate at "
              f"{words[r['acceleration_limit_bound']]} {r['acceleration_limit_m_s2']:.3g} m/s^2, wait "
              f"{'> 300' if math.isnan(wait) else f'{wait * 1e3:.1f}'} ms after a 10 mm move at "
              f"{args.move_accel:g} m/s^2")
    _print_outputs(args)
    return 0


def _envelope(args, g):
    import kinematics as kin
    from errors import InputModel, NominalState, analytic_model
    from sim import largest_below, move_errors, scan_errors, wait_after_move

    speeds = sorted(v * 1e-3 for v in args.speeds)
    accels = sorted(args.accels)
    state = NominalState.from_tips(g, kin.measuring_points(g))
    sigma = {t: float(analytic_model(state, InputModel.from_table(g, t), mode=args.mode).sigma.min())
             for t in ("design", "actual")}
    settings, vm = _speed_settings(args, g)
    progress = Progress("dynamics envelope")
    thresholds = [args.fraction * sigma[t] for t in ("design", "actual")]
    with _MujocoWarningsAsErrors():
        rows, _ = scan_errors(vm, args.trajectories, speeds, duration=args.duration, accel=args.accel,
                              radius=args.radius * 1e-3, mode=args.mode, progress=progress)
        scan = np.max([rows[k]["cruise_max_dynamic_error_m"] for k in args.trajectories], axis=0)
        moves, move_lengths = move_errors(vm, accels, mode=args.mode)
        move, waits, (run, events) = wait_after_move(vm, thresholds, move_accel=args.move_accel, mode=args.mode)
    progress.close()
    tables = {}
    for (t, thr), wait in zip(zip(("design", "actual"), thresholds), waits):
        vmax, vb = largest_below(speeds, scan, thr)
        amax, ab = largest_below(accels, moves, thr)
        tables[t] = {"am_sigma_m": sigma[t], "threshold_m": thr, "speed_limit_m_s": vmax, "speed_limit_bound": vb,
                     "acceleration_limit_m_s2": amax, "acceleration_limit_bound": ab, "wait_after_move_s": wait}
    out = {"mode": args.mode, "frame": args.frame, "fraction": args.fraction, "tables": tables,
           "speeds_m_s": speeds, "scan_cruise_max_dynamic_error_m": scan.tolist(), "accelerations_m_s2": accels,
           "move_max_dynamic_error_m": moves.tolist(), "move_lengths_m": move_lengths, "wait_move": move, "integrator": settings.integrator,
           "timestep_s": settings.timestep,
           "definition": "am_sigma_m: the AM's smallest per-axis sigma over the 30 points (Table 1 column); the speed "
                         "limit from the scans' cruise (line and arc), the acceleration limit from moves "
                         "with 0.2 s sin^2 ramps and 50 ms at the cruise speed (move_lengths_m); bound 'above': no scanned value failed (the limit is at least it), "
                         "'below': the smallest failed"}
    return out, (run, vm, events)
