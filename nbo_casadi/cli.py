"""Command-line entry points. ``nbo-solve SCENARIO.yaml`` runs one simulation.

Exit codes: 0 success, 2 bad input (scenario file, flags, an output folder that holds
another scenario's results or that another process is writing), 1 an unexpected error
(after whatever results exist have been written).

Output folders: one writer at a time (:class:`~nbo_casadi.results.OutputLock`, the second
process exits 2 naming the first); ``nbo-solve`` does not overwrite the ``results.json`` of
another scenario without ``--force``; every file is written atomically.

Figures: on Linux with a second core ``nbo-solve`` forks a figure worker at its start, which
imports matplotlib while the run goes and then draws the two figures (the same bytes as drawn
in-process); it ends with its parent, however that ends.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .scenario import POLICIES, SEARCHES, ScenarioError, load_scenario, parse_set

EXIT_OK, EXIT_ERROR, EXIT_BAD_INPUT = 0, 1, 2


def _solve_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="nbo-solve",
        description="Simulate decentralized NBO guidance of a UAV team on a scenario file.",
    )
    ap.add_argument("scenario", help="scenario YAML file (see scenarios/)")
    ap.add_argument("--out", help="output folder (default: out/<scenario name>)")
    ap.add_argument("--seed", type=int, help="seed of the run (default: the scenario's)")
    ap.add_argument("--steps", type=int, help="simulation steps (default: the scenario's)")
    ap.add_argument("--beta", type=float, help="weight of the communication cost")
    ap.add_argument("--policy", choices=POLICIES, help="planner (default: the scenario's)")
    ap.add_argument("--search", choices=SEARCHES, help="comm-sequence search")
    _add_set(ap)
    ap.add_argument(
        "--animate",
        action="store_true",
        help="also write trajectory.gif (and trajectory.mp4 where ffmpeg is there)",
    )
    ap.add_argument("--quiet", action="store_true", help="no progress bar and no table")
    ap.add_argument(
        "--force", action="store_true", help="overwrite another scenario's results in --out"
    )
    return ap


def _add_set(ap: argparse.ArgumentParser) -> None:
    """The ``--set KEY=VALUE`` option of nbo-solve and nbo-inspect."""
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override, dotted key and YAML value (repeatable; the flags above win)",
    )


def summary_table(metrics: dict, scenario=None) -> str:
    """The run summary as an aligned two-column table (``scenario``: for the GOSPA / OSPA
    order and cut-off in the label)."""
    p = 2.0 if scenario is None else scenario.ospa_order
    c = 100.0 if scenario is None else scenario.ospa_cutoff
    rows = [
        ("average target-location error [m^2]", f"{metrics['avg_location_error']:.3f}"),
        ("average communication cost (team, per step)", f"{metrics['avg_comm_cost']:.3f}"),
        ("mean target-to-nearest-UAV distance [m]", f"{metrics['avg_target_uav_distance']:.1f}"),
        (
            f"GOSPA / OSPA [m] (p = {p:g}, c = {c:g} m)",
            f"{metrics['avg_gospa']:.3f} / {metrics['avg_ospa']:.3f}",
        ),
        ("mean position-covariance trace [m^2]", f"{metrics['avg_position_cov_trace']:.2f}"),
        ("messages sent", f"{metrics['messages_sent']}"),
        ("decisions made", f"{metrics['decisions']}"),
        ("NLP solves", f"{metrics['solves']}"),
        ("time per decision, median [s]", f"{metrics['decision_time_median']:.3f}"),
        ("time per decision, p95 [s]", f"{metrics['decision_time_p95']:.3f}"),
        ("solver failures (NLP solves)", f"{metrics['solver_failures']}"),
        ("fallback decisions", f"{metrics['fallbacks']}"),
        ("minimum UAV distance, at the steps [m]", f"{metrics['min_uav_distance']:.2f}"),
        (
            "minimum UAV distance, between steps [m]",
            f"{metrics['min_uav_distance_between_steps']:.2f}",
        ),
        ("steps closer than the separation", f"{metrics['separation_violations']}"),
        ("plans short of the separation", f"{metrics['planned_separation_violations']}"),
    ]
    if scenario is not None and scenario.comm_budget > 0:  # C is each agent's own mean
        rows[2:2] = [
            ("comm budget C (each agent, per step)", f"{scenario.comm_budget:.3f}"),
            (
                "average communication cost (each agent, per step)",
                f"{metrics['avg_comm_cost'] / scenario.n_uavs:.3f}",
            ),
        ]
    if metrics.get("recoverable_start") is not None:  # the backup-circle guarantee
        from .backup import outside_guarantee

        gap = None if scenario is None else outside_guarantee(scenario)
        said = "separation guaranteed" if gap is None else "separation not guaranteed here"
        rows += [
            (f"start recoverable ({said})", str(metrics["recoverable_start"])),
            ("steps with an uncertified UAV pair", f"{metrics['uncertified_steps']}"),
            ("decisions that flew the backup circle", f"{metrics['backup_decisions']}"),
            ("decisions that flew a blend toward it", f"{metrics['blended_decisions']}"),
        ]
    if "steps_beyond_model" in metrics:  # a flown world's departures from the protocol's model
        rows += [
            ("flight outside its disk, at most [m]", f"{metrics['max_flown_excess']:.2f}"),
            ("reached disk off the computed one, at most [m]", f"{metrics['max_flown_shift']:.2f}"),
            ("steps beyond planner.disk_excess / centre_shift", f"{metrics['steps_beyond_model']}"),
        ]
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)


def warn_unrecoverable(scenario, prog: str) -> None:
    """Say on stderr when the world flies outside what the separation is proved for
    (:func:`nbo_casadi.backup.outside_guarantee`), and when the start is outside its
    recoverable set (docs/model.md, 11): which pairs the guarantee does not cover until
    they are parted."""
    if scenario.min_separation <= 0 or scenario.n_uavs < 2:
        return
    import numpy as np

    from . import backup
    from .simulation import uncertified_pairs

    gap = backup.outside_guarantee(scenario)
    if gap is not None:
        print(
            f"{prog}: warning: the {scenario.min_separation:g} m separation is not guaranteed "
            f"in this world: {gap}",
            file=sys.stderr,
        )

    states = np.array(scenario.uav_states, float)
    pairs = uncertified_pairs(states, backup.initial_sides(states, scenario), scenario)
    if pairs:
        listed = ", ".join(f"{a}-{b}" for a, b in pairs)
        print(
            f"{prog}: warning: the start is outside the recoverable set of the "
            f"{scenario.min_separation:g} m separation: the backup circles of UAV pairs "
            f"{listed} overlap, so the separation is not guaranteed for them until the plans "
            "part them (each step's 'uncertified_pairs' in results.json)",
            file=sys.stderr,
        )


def solve_main(argv: list[str] | None = None) -> int:
    """``nbo-solve``: run the scenario, print a summary, write results.json and trajectory.png."""
    args = _solve_parser().parse_args(argv)
    overrides = {
        "steps": args.steps,
        "seed": args.seed,
        "planner.beta": args.beta,
        "policy": args.policy,
        "planner.search": args.search,
    }
    try:
        overrides = {**parse_set(args.set), **{k: v for k, v in overrides.items() if v is not None}}
        scenario = load_scenario(args.scenario, overrides)
    except ScenarioError as exc:
        print(f"nbo-solve: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    out = Path(args.out) if args.out else Path("out") / scenario.name
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(
            f"nbo-solve: error: cannot create output folder {out}: {exc.strerror}", file=sys.stderr
        )
        return EXIT_BAD_INPUT

    from .results import FolderInUse, OutputLock

    # forked before the folder's lock is taken (a child holding its descriptor would hold
    # the lock); it imports matplotlib on a free core while the run goes
    figure_worker = start_figure_worker()
    try:
        with OutputLock(out, "nbo-solve"):
            return _solve_into(args, scenario, out, figure_worker)
    except FolderInUse as exc:
        print(f"nbo-solve: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        if figure_worker is not None:
            figure_worker.shutdown(wait=True, cancel_futures=True)


def _solve_into(args, scenario, out: Path, figure_worker) -> int:
    """The run of ``nbo-solve`` once the output folder is locked."""
    from .results import StepLog, results_scenario_name, write_results
    from .simulation import SimulationError, run

    results_path = out / "results.json"
    if results_path.exists() and not args.force:
        owner = results_scenario_name(results_path)
        if owner != scenario.name:
            what = f"scenario '{owner}'" if owner else "something that is not nbo-solve results"
            print(
                f"nbo-solve: error: {results_path} holds {what}, not '{scenario.name}'; use "
                "another --out, or --force to overwrite it",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT

    warn_unrecoverable(scenario, "nbo-solve")
    progress = None
    if not args.quiet:
        from tqdm import tqdm

        def progress(steps):
            return tqdm(steps, desc=f"{scenario.name} ({scenario.policy})", unit="step")

    # the per-step log streams to disk as the run goes (memory stays flat over long runs)
    with StepLog(out / ".steps.jsonl") as log:
        try:
            result = run(scenario, progress=progress, log=log)
        except SimulationError as exc:  # keep every completed step
            write_results(exc.partial, results_path)
            print(
                f"nbo-solve: error: {exc}; the completed steps are in {results_path}",
                file=sys.stderr,
            )
            return EXIT_ERROR
        write_results(result, results_path)
        written = [results_path, *draw_figures(result, out, figure_worker)]
        if args.animate:
            written += _animate(
                result.steps,
                out / "trajectory.gif",
                result.title,
                args.quiet,
                result.scenario.max_range,
            )
    if not args.quiet:
        print(summary_table(result.metrics, scenario))
        print("wrote " + ", ".join(str(p) for p in written))
    return EXIT_OK


def _import_figures(parent: int) -> None:
    """The figure worker's start: ignore Ctrl-C (the parent stops it), end with the parent
    however it ends (Linux's parent-death signal), and import matplotlib."""
    import ctypes
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != parent:  # the parent ended before the signal was asked for
        os._exit(0)
    from . import plots  # noqa: F401


def start_figure_worker():
    """A one-process pool, forked now, that imports matplotlib while the run goes, so that
    the figures do not wait for it (about 0.4 s of a short run). Only on Linux (where fork
    is safe and a forked child runs nothing of the caller's script) with a second core;
    None otherwise, and the figures are drawn in this process."""
    import multiprocessing

    if not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2:
        return None
    from concurrent.futures import ProcessPoolExecutor

    try:
        pool = ProcessPoolExecutor(
            1,
            mp_context=multiprocessing.get_context("fork"),
            initializer=_import_figures,
            initargs=(os.getpid(),),
        )
        pool.submit(int)  # start the worker (and its imports) now
    except (OSError, RuntimeError, ValueError):
        return None
    return pool


def _draw(name: str, result, path: Path) -> None:
    """Figure ``name`` ("trajectory" or "report") of ``result`` into ``path``."""
    if name == "trajectory":
        result.plot_trajectories(path)
    else:
        result.plot_report(path)


def draw_figures(result, out: Path, worker=None) -> list[Path]:
    """trajectory.png and report.png of ``result`` in ``out`` (each written atomically), in
    ``worker`` (:func:`start_figure_worker`) when there is one, else here; a worker that
    died leaves the drawing to this process."""
    from concurrent.futures.process import BrokenProcessPool
    from contextlib import ExitStack

    from .results import atomic_path

    paths = {name: out / f"{name}.png" for name in ("trajectory", "report")}
    with ExitStack() as stack:
        temps = {n: stack.enter_context(atomic_path(p, suffix=".png")) for n, p in paths.items()}
        drawn = False
        if worker is not None:
            try:
                for future in [worker.submit(_draw, n, result, tmp) for n, tmp in temps.items()]:
                    future.result()
                drawn = True
            except BrokenProcessPool:
                pass  # the worker died: draw here
        if not drawn:
            for name, tmp in temps.items():
                _draw(name, result, tmp)
    return list(paths.values())


def _animate(steps, path: Path, title: str, quiet: bool, max_range: float = 0.0) -> list[Path]:
    """trajectory.gif (and .mp4 with ffmpeg), written atomically, with a progress bar."""
    from .plots import animate
    from .results import atomic_path

    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=len(steps), desc="animation", unit="frame")
    try:
        with atomic_path(path, suffix=".gif") as tmp:
            tick = None if bar is None else lambda i, n: bar.update(1)
            made = animate(steps, tmp, title, tick, max_range)
            extra = [p for p in made if p.suffix == ".mp4"]
    finally:
        if bar is not None:
            bar.close()
    out = [path]
    for mp4 in extra:  # the mp4 lands beside the temporary gif: give it its final name
        final = path.with_suffix(".mp4")
        mp4.replace(final)
        out.append(final)
    return out


def _mc_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="nbo-mc",
        description="Monte Carlo study: a grid of (policy, beta, overrides) x runs, resumable.",
        epilog="examples:  nbo-mc scenarios/two_uav_beta_study.yaml --workers 2\n"
        "           nbo-mc scenarios/two_uav.yaml --runs 50 --policy nbo --beta 1 50 100\n"
        "           nbo-mc --plot out/mc/two_uav_mc/results.jsonl",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("file", nargs="?", help="study YAML (has 'scenario:') or scenario YAML")
    ap.add_argument("--runs", type=int, help="runs per cell (default: the study's, or 10)")
    ap.add_argument("--seed", type=int, help="study seed (default: the study's / scenario's)")
    ap.add_argument("--policy", nargs="+", choices=POLICIES, help="grid axis: policies")
    ap.add_argument("--beta", nargs="+", type=float, help="grid axis: values of beta")
    ap.add_argument("--steps", type=int, help="simulation steps of every run")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override for every cell (dotted key; a YAML list makes a grid axis)",
    )
    ap.add_argument("--out", help="output folder (default: out/mc/<study>)")
    ap.add_argument("--workers", type=int, default=0, help="worker processes (default: cores)")
    ap.add_argument("--dask", action="store_true", help="start a local dask cluster")
    ap.add_argument("--scheduler", help="address of an existing dask scheduler")
    ap.add_argument("--plot", metavar="RESULTS", help="only draw the CDF plots of a results file")
    ap.add_argument("--no-plot", action="store_true", help="do not draw plots at the end")
    ap.add_argument(
        "--baseline",
        metavar="CELL",
        help="cell the paired-difference plots subtract, run by run (default: the first)",
    )
    ap.add_argument(
        "--retry-failed", action="store_true", help="run again the runs recorded as failed"
    )
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def mc_main(argv: list[str] | None = None) -> int:
    """``nbo-mc``: run (or resume) a Monte Carlo study; print the per-cell summary table."""

    from .montecarlo import (
        Engine,
        StudyError,
        format_table,
        interrupt_on_sigterm,
        load_study,
        plot_results,
        read_results,
        summarize_cells,
    )

    args = _mc_parser().parse_args(argv)
    interrupt_on_sigterm()

    def bad(msg: str) -> int:
        print(f"nbo-mc: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT

    if args.plot:
        if args.file:
            return bad("--plot takes a results file and no study")
        try:
            records, note = read_results(args.plot)
        except StudyError as exc:
            return bad(str(exc))
        if not records:
            return bad(f"{args.plot}: no run records (missing or empty file)")
        out = Path(args.out) if args.out else Path(args.plot).parent
        try:
            paths = plot_results(records, out, baseline=args.baseline)
        except ValueError as exc:
            return bad(str(exc))
        for path in paths:
            print(f"wrote {path}")
        print(format_table(summarize_cells(records)))
        return EXIT_OK
    if not args.file:
        return bad("give a study or scenario YAML (or --plot RESULTS)")
    if args.runs is not None and args.runs < 1:
        return bad(f"--runs must be >= 1, got {args.runs}")
    grid, common = {}, {}
    if args.policy:
        grid["policy"] = list(dict.fromkeys(args.policy))
    if args.beta:
        grid["planner.beta"] = list(dict.fromkeys(args.beta))
    if args.steps is not None:
        common["steps"] = args.steps
    try:
        overrides = parse_set(args.set)
    except ScenarioError as exc:
        return bad(str(exc))
    for key, value in overrides.items():
        (grid if isinstance(value, list) else common)[key] = value
    try:
        study = load_study(args.file, args.runs, args.seed, grid, common, args.out)
        engine = Engine(args.workers, args.scheduler, args.dask)
    except StudyError as exc:
        return bad(str(exc))
    from .results import FolderInUse, OutputLock

    lock = OutputLock(study.out, "nbo-mc")
    try:
        lock.acquire()  # held to the end: results, summary and plots have one writer
    except FolderInUse as exc:
        return bad(str(exc))
    except OSError as exc:
        return bad(f"cannot use the output folder {study.out}: {exc.strerror}")
    try:
        return _run_study_locked(args, study, engine, bad)
    finally:
        lock.release()


def _run_study_locked(args, study, engine, bad) -> int:
    from .montecarlo import (
        StudyError,
        code_versions,
        plot_results,
        run_study,
        write_summary,
    )

    try:
        with engine:
            outcome = run_study(
                study, engine, progress=not args.quiet, retry_failed=args.retry_failed
            )
    except StudyError as exc:
        return bad(str(exc))
    except KeyboardInterrupt:
        print(
            "nbo-mc: interrupted; finished runs are saved, re-run the same command to resume",
            file=sys.stderr,
        )
        return EXIT_ERROR
    except Exception as exc:  # the engine itself failed (a worker died, the cluster went away)
        print(
            f"nbo-mc: error: {type(exc).__name__}: {exc}; finished runs are saved in "
            f"{study.results_path}, re-run the same command to resume",
            file=sys.stderr,
        )
        return EXIT_ERROR
    js, md, table = write_summary(study, outcome)
    print(table)
    versions = code_versions(outcome.records)
    if len(versions) > 1:
        print(
            f"nbo-mc: warning: these runs were computed by {len(versions)} versions of the code "
            f"({', '.join(f'{v}: {n} runs' for v, n in versions.items())})",
            file=sys.stderr,
        )
    print(
        f"{outcome.computed} run(s) computed in {outcome.seconds:.1f} s, {outcome.skipped} "
        f"skipped (already done); results {study.results_path}, summary {md}"
    )
    if not args.no_plot:
        order = [c.name for c in study.cells]
        try:
            paths = plot_results(outcome.records, study.out, order, baseline=args.baseline)
        except ValueError as exc:
            return bad(str(exc))
        for path in paths:
            print(f"wrote {path}")
    if outcome.failed:
        print(f"nbo-mc: {outcome.failed} run(s) failed (status 'error')", file=sys.stderr)
        return EXIT_ERROR
    return EXIT_OK


def _inspect_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="nbo-inspect",
        description="Show the NBO NLP an agent solves at one step of a scenario: sizes, "
        "bounds, derivative structure, comm candidates; optionally solve, draw, export.",
    )
    ap.add_argument("scenario", help="scenario YAML file (see scenarios/)")
    ap.add_argument("--agent", type=int, default=0, help="the planning agent (default 0)")
    ap.add_argument("--policy", choices=POLICIES, help="planner (default: the scenario's)")
    ap.add_argument("--step", type=int, default=0, help="simulate to this step first (0)")
    ap.add_argument("--solve", action="store_true", help="solve and break the cost down")
    ap.add_argument("--spy", metavar="FILE.png", help="sparsity of the Jacobian and Hessian")
    ap.add_argument("--export", metavar="DIR", help="write .casadi solver, C code and JSON")
    ap.add_argument("--json", action="store_true", help="machine-readable report on stdout")
    _add_set(ap)
    return ap


def inspect_main(argv: list[str] | None = None) -> int:
    """``nbo-inspect``: print (or --json) what is inside agent I's NLP at step K. Unless
    ``NBO_COMPILE`` says otherwise it waits for a structure's compiled library, so that it
    reports (and times) the solver later runs use."""
    import json

    from .compile import COMPILE_ENV

    args = _inspect_parser().parse_args(argv)
    os.environ.setdefault(COMPILE_ENV, "wait")

    def bad(msg: str) -> int:
        print(f"nbo-inspect: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT

    try:
        overrides = parse_set(args.set)
        if args.policy is not None:
            overrides["policy"] = args.policy
        scenario = load_scenario(args.scenario, overrides)
    except ScenarioError as exc:
        return bad(str(exc))
    if args.spy and not Path(args.spy).resolve().parent.is_dir():
        return bad(f"--spy {args.spy}: the folder {Path(args.spy).parent} does not exist")
    if args.export:
        try:
            Path(args.export).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            return bad(f"--export {args.export}: cannot create the folder ({exc.strerror})")

    from .inspection import InspectError, export, format_report, inspect, spy
    from .results import to_jsonable

    try:
        report, problem, records = inspect(scenario, args.agent, args.policy, args.step, args.solve)
    except InspectError as exc:
        return bad(f"{args.scenario}: {exc}")
    if args.spy:
        report["spy"] = str(spy(problem, args.spy))
    if args.export:
        report["export"] = export(problem, report, records[0], args.export)
    if args.json:
        print(json.dumps(to_jsonable(report), indent=1, allow_nan=False))
    else:
        print(format_report(report))
        if "spy" in report:
            print(f"wrote {report['spy']}")
        for path in report.get("export", {}).values():
            print("wrote " + ", ".join([path] if isinstance(path, str) else path))
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(solve_main())
