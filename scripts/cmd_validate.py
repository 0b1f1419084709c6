"""``tetracmm validate``: the simulator as ground truth for the analytic model (the main job)."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

from .common import (CLI_MODES, Progress, UsageError, add_executor_arguments, dump_json, int_at_least, load,
                     add_sources_argument, make_executor, seed)
from .outputs import Outputs

__all__ = ["register", "FILES"]

#: the set of files one run writes into --out DIR (validation.json last: it lists the others' SHA-256)
FILES = ("report.md", "validation.rrd", "fig10_workspace.png", "fig12_errors.png", "fig13_am_vs_mc.png",
         "validation.json")


def register(sub) -> None:
    p = sub.add_parser("validate", help="check the analytic FK and error model against the MuJoCo machine")
    p.add_argument("--out", metavar="DIR", default="out/validation",
                   help="directory for report.md, validation.json, validation.rrd and the figures "
                        "(default out/validation; created if missing)")
    p.add_argument("--machines", type=int, default=500, metavar="M",
                   help="virtual machines per ensemble (default 500)")
    p.add_argument("--seed", type=seed, default=0, help="seed of every random stream (default 0)")
    p.add_argument("--points", type=int, default=30, metavar="N", help="use the first N of the 30 measuring points")
    p.add_argument("--configurations", type=int, default=200, metavar="N",
                   help="random configurations of the nominal quasi-static check (default 200)")
    p.add_argument("--mc", type=int, default=10_000, metavar="TRIALS", help="Monte Carlo trials (default 10000)")
    p.add_argument("--mode", nargs="+", choices=CLI_MODES, default=["encoder"], metavar="MODE",
                   help=f"measuring modes of the ensembles and the 30-point experiments, one or more of "
                        f"{', '.join(CLI_MODES)} (default encoder; the first one's makes Figs 12 and 13); the "
                        "nominal agreement and the column check judge every mode")
    p.add_argument("--en-machines", type=int_at_least(0), default=20, metavar="M",
                   help="machines of the reduced E_n coverage check of the task uncertainty (uncalibrated, Table 1 "
                        "actual values; default 20, 0 leaves it out; the full check: uncertainty --validate)")
    add_sources_argument(p, "the ensembles' sources: table (Table 1's, machines and AM; default) or all (every machine "
                        "also holds its guides' straightness and pitch/yaw, joints' run-out, lasers' linearity and a "
                        "temperature field from the thermal epsilons; the AM the same sources)")
    p.add_argument("--elastic-machines", type=int_at_least(0), default=None, metavar="M",
                   help="machines of each ensemble on the elastic-thermal twin (with --sources all; default "
                        "sim.validation.ELASTIC_MACHINES = 200 or --machines if fewer, a reduced run: its equilibria "
                        "cost ~4x the rigid twin's loop closures; 500 for the full one; 0 leaves them out)")
    p.add_argument("--json", action="store_true", help="print validation.json on stdout too")
    add_executor_arguments(p)
    p.set_defaults(run=run)


def run(args) -> int:
    if args.machines < 10:
        raise UsageError(f"--machines must be >= 10, got {args.machines}")
    if not 1 <= args.points <= 30:
        raise UsageError(f"--points must be in 1..30, got {args.points}")
    if args.configurations < 1:
        raise UsageError(f"--configurations must be >= 1, got {args.configurations}")
    if args.mc < 100:
        raise UsageError(f"--mc must be >= 100, got {args.mc}")
    if args.elastic_machines is not None and 0 < args.elastic_machines < 10:
        raise UsageError(f"--elastic-machines must be 0 or >= 10, got {args.elastic_machines}")
    if args.elastic_machines is not None and args.sources != "all":
        raise UsageError("--elastic-machines needs --sources all (the elastic-thermal twin holds every source)")
    # nothing here renders with MuJoCo: its import then skips loading GLFW for a GL context (~0.15 s
    # before the workers start); a MUJOCO_GL set by the user is kept
    os.environ.setdefault("MUJOCO_GL", "disable")
    from kinematics import compute_workspace, measuring_points
    from sim.validation import ELASTIC_MACHINES, run_validation

    from .report_validation import headline_table, render_report

    g = load(args)
    out = Path(args.out)
    with Outputs() as outputs, make_executor(args) as ex:
        stage = outputs.directory(out, "--out")  # the run's files are written here, moved into --out at the end
        bars = {}

        def progress(name, done, total):
            bar = bars.setdefault(name, Progress(f"{name:22s}"))
            bar(done, total)

        parallel = ex if ex.workers > 1 else None
        # local workers share this file system and draw the figures; a Dask cluster's may not:
        # with --scheduler the files are written here
        draw = parallel is not None and ex.kind == "processes"
        points = measuring_points(g)[: args.points]
        modes = tuple(dict.fromkeys(args.mode))
        # the workspace, the first mode's 30-point experiment and Figs 10, 12, 13 are one long task
        # (one process pays matplotlib's import): first in the queue, it runs beside the checks
        figures_task = (ex.submit(_workspace_points30_and_figures, g, points, args.seed, args.mc, stage, modes[0])
                        if draw else None)
        ws_task = (_Part(figures_task, 0) if draw else ex.submit(compute_workspace, g) if parallel else None)
        p30_task = _Part(figures_task, 1) if draw else None
        # the recording is written here at the end; its modules load meanwhile, beside the workers
        warm = threading.Thread(target=_import_recording_modules, daemon=True) if draw else None
        if warm is not None:
            warm.start()
        recording = {}

        def log_nominal_early(nominal):  # on a thread of run_validation, as soon as the nominal run is back
            from sim.validation import ValidationRecording

            warm.join()
            rec = ValidationRecording(stage / "validation.rrd", g, outputs.run_id)
            rec.log_nominal(nominal)  # the recording's largest part, now instead of in the tail
            recording["rec"] = rec
        result = run_validation(g, machines=args.machines, seed=args.seed, points=points,
                                configurations=args.configurations, mc_trials=args.mc, modes=modes,
                                executor=parallel, progress=progress, points30=p30_task,
                                en_machines=args.en_machines, sources=args.sources,
                                elastic_machines=min(ELASTIC_MACHINES, args.machines) if args.elastic_machines is None
                                else args.elastic_machines, on_nominal=log_nominal_early if warm is not None else None)
        ws = ws_task.result() if ws_task is not None else compute_workspace(
            g, progress=lambda d, t: progress("workspace (Fig 10)", d, t))
        ex.release()  # every task is done: the workers exit while the files are written
        for bar in bars.values():
            bar.close()
        if warm is not None:
            warm.join()
        figures = _outputs(result, ws, points, g, stage, outputs.run_id, drawn=draw, recording=recording.get("rec"))
        run_record = {k: v for k, v in outputs.manifest().items() if k != "files"}
        (stage / "report.md").write_text(render_report(result, figures, run=run_record))
        data = result.to_dict()
        data["workspace"] = ws.to_dict()
        data["run"] = outputs.manifest()  # run id, time, command line, SHA-256 of every other file
        (stage / "validation.json").write_text(json.dumps(data, indent=2))
    if args.json:
        dump_json(data)
    else:
        print(headline_table(result))
        print(f"\n{'PASSED' if result.passed else 'FAILED'} in {result.wall_seconds:.1f} s; wrote "
              f"{out / 'report.md'}, validation.json, validation.rrd (open with: rerun {out / 'validation.rrd'}) "
              f"and the Fig 10, 12, 13 PNGs (run {outputs.run_id})")
    return 0 if result.passed else 1


class _Part:
    """One item of a pending task's tuple result, as an object with ``result()``."""

    def __init__(self, task, index: int):
        self.task, self.index = task, index

    def result(self):
        return self.task.result()[self.index]


def _import_recording_modules() -> None:
    """Load what writing the recording needs (rerun, and pyarrow for its blueprint; pyarrow imports
    pandas at its first array if pandas is installed: ~0.6 s in all). The machine's meshes need no
    trimesh (sim.rrd makes its primitives). scipy.special first: the main thread's first scipy import
    (the checks' chi-square intervals) is that module; with it loaded here first, the main thread at
    most waits for that one module's lock while holding none (two threads each holding one module
    and waiting for the other's could deadlock)."""
    import importlib.util

    import scipy.special  # noqa: F401
    import pyarrow  # noqa: F401
    import rerun  # noqa: F401
    import rerun.blueprint  # noqa: F401

    if importlib.util.find_spec("pandas") is not None:
        import pandas  # noqa: F401


def _workspace_points30_and_figures(g, points, seed, mc_trials, out, mode="encoder"):
    """The workspace and its Fig 10, the 30-point experiment and its Figs 12 and 13 (one task):
    ``(workspace, points30)``."""
    from kinematics import compute_workspace
    from sim.validation import points30_experiment

    from .figures import workspace_figure
    from .figures_errors import am_vs_mc_figure, volumetric_figure

    ws = compute_workspace(g)
    workspace_figure(ws, out / "fig10_workspace.png", points=points)
    p30 = points30_experiment(g, points, seed=seed, mc_trials=mc_trials, mode=mode)
    volumetric_figure(p30.budget, out / "fig12_errors.png", measured=p30.error_vs_master,
                      measured_label="micro-CMM vs master CMM (virtual)")
    am_vs_mc_figure(p30.budget, out / "fig13_am_vs_mc.png")
    return ws, p30


def _outputs(result, ws, points, g, out, run_id, drawn=False, recording=None):
    """The figures and the recording (its id the run's), written here (the figures only if not
    ``drawn`` already by their task; the recording into ``recording`` if it was opened already, a
    ``sim.validation.ValidationRecording``). Returns the figures' {caption: file name}."""
    from sim.validation import write_validation_rrd

    from .figures import workspace_figure
    from .figures_errors import am_vs_mc_figure, volumetric_figure

    p30 = result.points30
    jobs = {
        "Fig 10: workspace and measuring points": (workspace_figure, (ws, out / "fig10_workspace.png"),
                                                   {"points": points}),
        "Fig 12: micro-CMM vs master CMM, AM and MC volumetric 3σ": (
            volumetric_figure, (p30.budget, out / "fig12_errors.png"),
            {"measured": p30.error_vs_master, "measured_label": "micro-CMM vs master CMM (virtual)"}),
        "Fig 13: AM versus MC": (am_vs_mc_figure, (p30.budget, out / "fig13_am_vs_mc.png"), {}),
    }
    figures = {k: (a[1] if drawn else fn(*a, **kw)).name for k, (fn, a, kw) in jobs.items()}
    write_validation_rrd(out / "validation.rrd", result, g, recording_id=run_id, recording=recording)
    return figures
