"""The summary of a pass: ``summary.json`` (the dict as it is) and ``summary.md`` (its
text: configuration, the claims' verdicts, the targets, the two objectives per beta, the
trade-off curves, the sensitivity table, the network study, the sensing study, the per-cell
table, the figures, the cost)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ..montecarlo import format_table
from ..results import write_json
from .budget_study import budget_markdown
from .fig9_study import fig9_markdown
from .figures import SMALL_DPI
from .network_study import network_markdown
from .objective_study import objective_markdown
from .paper import OBJECTIVES, PAPER
from .scaling_study import scaling_markdown
from .sensing_study import sensing_markdown


def _fmt(x, digits=2):
    """A number, flag, mapping or list as the summary prints it."""
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return "nan" if not math.isfinite(x) else f"{x:.{digits}f}"
    if isinstance(x, dict):
        if not x:
            return "none"
        return ", ".join(f"{k}: {_fmt(v, digits)}" for k, v in x.items())
    if isinstance(x, list):
        return "[" + ", ".join(_fmt(v, digits) for v in x) + "]"
    return str(x)


def summary_markdown(summary: dict) -> str:
    """``summary.md``: the text of a pass's summary (the dict written to ``summary.json``)."""
    cfg = summary["config"]
    lines = [
        "# The paper's section 6, reproduced",
        "",
        f"Studies: {', '.join(cfg['studies'])}. Configuration: runs-scale {cfg['runs_scale']} "
        f"(runs: {_fmt(cfg['runs'])}), steps {cfg['steps']}, H = {cfg['horizon']}, search "
        f"{cfg['search']}, study seed {cfg['seed']}, {cfg['engine']}.",
        "",
    ]
    if not cfg["paper_size"]:
        lines += [
            "**This is a reduced-size pass** (fewer runs, shorter runs or a shorter horizon "
            "than the paper): the verdicts below are indications, not a reproduction at the "
            "paper's size.",
            "",
        ]
    fewer = [
        f"{cfg['runs'][kind]} per {what} (default {PAPER['runs_' + kind]})"
        for kind, study, what in (
            ("tradeoff", "tradeoff", "trade-off point"),
            ("sens", "sensitivity", "sensitivity cell"),
            ("network", "network", "network-study cell"),
            ("objectives", "objectives", "objective-front point"),
            ("budget", "budget", "comm budget"),
            ("fig9", "fig9", "Fig 9 window cell"),
            ("sensing", "sensing", "sensing-study cell"),
            ("scaling", "scaling", "scaling-study cell"),
        )
        if study in cfg["studies"] and cfg["runs"][kind] < PAPER["runs_" + kind]
    ]
    if fewer:
        lines += ["Fewer runs than this tool's defaults: " + "; ".join(fewer) + ".", ""]
    mixed = {k: v for k, v in summary["code_versions"].items() if len(v) > 1}
    if mixed:
        lines += [
            "**Warning:** runs of " + ", ".join(mixed) + " were computed by more than one "
            f"version of the code (resumed across a code change): {_fmt(mixed)}.",
            "",
        ]
    if summary["claims"]:
        lines += [
            "## Claims of the paper",
            "",
            "| claim | verdict | numbers |",
            "| --- | --- | --- |",
        ]
        for c in summary["claims"]:
            nums = "; ".join(f"{k}: {_fmt(v, 3)}" for k, v in c["numbers"].items())
            lines.append(f"| {c['claim']} | **{c['verdict']}** | {nums} |")
        lines.append("")
    if summary["targets"]:
        lines += [
            "## Targets",
            "",
            "Held to the shipped objective (with the ECTG); the Eq. 6 column is the same target "
            "evaluated on the truncated objective's cells (paired seeds), for comparison.",
            "",
            f"| target | {OBJECTIVES['shipped']} | {OBJECTIVES['none']} |",
            "| --- | --- | --- |",
        ]
        for t in summary["targets"]:
            cols = []
            for ectg in OBJECTIVES:
                res = t["by_objective"].get(ectg)
                if res is None:
                    cols.append("-")
                    continue
                nums = "; ".join(f"{k}: {_fmt(v, 3)}" for k, v in res["numbers"].items())
                cols.append(f"**{res['status']}** ({nums})")
            lines.append(f"| {t['target']} | {cols[0]} | {cols[1]} |")
        lines.append("")
    obj = summary["objectives"]
    if obj:
        lines += [
            "## Shipped objective vs Eq. 6, per beta",
            "",
            f"two_uav, the first {obj['runs']} runs of each cell (paired seeds); references "
            "(greedy, fixed, centralized) use the shipped objective. 'paired better' = fraction "
            "of seeds where this objective's error is below the other's at the same beta.",
            "",
            "| cell | runs | error mean | comm mean | target-UAV distance mean [m] | "
            "paired better |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for r in obj["nbo"] + obj["references"]:
            pb = r.get("paired_fraction_lower_error_than_other")
            lines.append(
                f"| {r['cell']} | {r['runs']} | {_fmt(r['error'])} | {_fmt(r['comm'], 3)} | "
                f"{_fmt(r['distance'], 1)} | {'-' if pb is None else _fmt(pb)} |"
            )
        lines.append("")
    if summary["tradeoff"]:
        lines += ["## Trade-off: error vs comm cost", ""]
        for scene, curve in summary["tradeoff"].items():
            lines += [
                f"{scene} ({curve['runs']} runs per point, paired seeds):",
                "",
                "| point | runs | error mean (SEM) | comm mean (SEM) | distance mean [m] |",
                "| --- | --- | --- | --- | --- |",
            ]
            pts = [(f"nbo, beta = {p['beta']:g}", p) for p in curve["nbo"]]
            pts += list(curve["references"].items())
            for label, p in pts:
                lines.append(
                    f"| {label} | {p['runs']} | {_fmt(p['error'])} ({_fmt(p['error_sem'])}) | "
                    f"{_fmt(p['comm'], 3)} ({_fmt(p['comm_sem'], 3)}) | "
                    f"{_fmt(p['distance'], 1)} |"
                )
            lines.append("")
        fig9 = next((t for t in summary["targets"] if t["target"].startswith("Fig 9")), None)
        if fig9 is not None:
            good = fig9["by_objective"]["shipped"]["numbers"]["betas_satisfying"]
            lines += [
                "Fig 9 claim on the three_uav curve (nbo comm <= 0.5 x fixed's and error <= "
                f"1.1 x fixed's): **{fig9['status']}** -- "
                + (
                    "betas satisfying it: " + ", ".join(f"{b:g}" for b in good)
                    if good
                    else "no beta of the curve satisfies it"
                )
                + ".",
                "",
            ]
    sens = summary["sensitivity"]
    if sens:
        lines += [
            "## Sensitivity: which verdicts move",
            "",
            f"two_uav, {sens['runs']} paired runs per cell; one value the paper does not give "
            "changed per row. Verdicts: "
            + "; ".join(f"({n + 1}) {v}" for n, v in enumerate(sens["verdicts"].values()))
            + ". 'moved' lists the verdicts that differ from the baseline row.",
            "",
        ]
        columns = [
            "variant",
            "value",
            "err nbo b1",
            "err nbo b100",
            "err greedy",
            "comm b1",
            "comm b100",
            "dist b1 [m]",
            "dist b100 [m]",
            "nbo1/greedy",
            *(f"({n + 1})" for n in range(len(sens["verdicts"]))),
            "moved",
        ]
        lines += ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
        for r in sens["rows"]:
            value = "-" if r["base"] is None else f"{_fmt(r['base'])} -> {_fmt(r['alt'])}"
            vs = " | ".join(_fmt(v) for v in r["verdicts"].values())
            moved = ", ".join(f"({list(sens['verdicts']).index(k) + 1})" for k in r["moved"]) or (
                "-" if r["variant"] == "baseline" else "none"
            )
            lines.append(
                f"| {r['variant']} ({r['what']}) | {value} | {_fmt(r['error']['nbo1'])} | "
                f"{_fmt(r['error']['nbo100'])} | {_fmt(r['error']['greedy'])} | "
                f"{_fmt(r['comm']['nbo1'], 3)} | {_fmt(r['comm']['nbo100'], 3)} | "
                f"{_fmt(r['distance']['nbo1'], 1)} | {_fmt(r['distance']['nbo100'], 1)} | "
                f"{_fmt(r['ratio_nbo1_over_greedy'])} | {vs} | {moved} |"
            )
        lines.append("")
    if summary.get("network"):
        lines += network_markdown(summary["network"], _fmt)
    if summary.get("objective_fronts"):
        lines += objective_markdown(summary["objective_fronts"], _fmt)
    if summary.get("comm_budget"):
        lines += budget_markdown(summary["comm_budget"], _fmt)
    if summary.get("fig9_window"):
        lines += fig9_markdown(summary["fig9_window"], _fmt)
    if summary.get("sensing"):
        lines += sensing_markdown(summary["sensing"], _fmt)
    if summary.get("scaling"):
        lines += scaling_markdown(summary["scaling"], _fmt)
    lines += ["## Per cell", ""]
    for name, rows in summary["cells"].items():
        lines += [f"{name}:", "", "```", format_table(rows), "```", ""]
    lines += ["## Figures", ""]
    lines += [f"- {k}: `{v}`" for k, v in summary["figures"].items()]
    if summary["small_figures"]:
        lines += ["", f"Small copies (dpi {SMALL_DPI}) in `{summary['small_figures']}`."]
    w = summary["wall_time_s"]
    est = summary["full_size_estimate"]
    lines += [
        "",
        "## Cost",
        "",
        f"Wall time of this invocation: {w['total']:.0f} s ("
        + ", ".join(f"{k} {v:.0f} s" for k, v in w.items() if k != "total")
        + f"); runs computed {_fmt(summary['runs_computed'])}, reused from earlier passes "
        f"{_fmt(summary['runs_reused'])}. Run wall times summed over every run in the results "
        f"(whichever pass computed it): {_fmt(summary['run_seconds_in_results'], 0)} s.",
        "",
        run_time_sentence(summary["run_time"]),
        "",
        f"Estimated runs-scale 1 pass of these studies (full run length, H = "
        f"{est['horizon_measured']}): {est['serial_hours']:.1f} h serial, "
        f"{est['wall_hours_with_workers']:.1f} h with {est['workers']} workers. {est['note']}.",
        "",
    ]
    return "\n".join(lines)


def run_time_sentence(rt: dict) -> str:
    """The sentence on the results' run time over every invocation (:func:`cost.run_time`)."""
    if not rt["stretches"]:
        return "No runs in the results."
    return (
        f"**Run time of these results: {rt['seconds'] / 3600:.2f} h** (the wall time during "
        f"which at least one of their runs was in progress, over {rt['stretches']} "
        f"stretch{'es' if rt['stretches'] > 1 else ''} of computing between "
        f"{rt['first_start']} and {rt['last_finish']}; a pass stopped and resumed counts its "
        "running time only)."
    )


def write_summary_files(summary: dict, out: Path) -> Path:
    """``out/summary.json`` and ``out/summary.md``; returns the path of the markdown."""
    write_json(summary, out / "summary.json")
    (out / "summary.md").write_text(summary_markdown(summary))
    return out / "summary.md"


RECORD_BEGIN = "<!-- nbo-reproduce --record: written by the tool, replaced by the next pass -->"
RECORD_END = "<!-- /nbo-reproduce --record -->"


def record_wall_time(path: Path, summary: dict, argv) -> Path:
    """Write the pass's wall time (total and per study), its configuration and its run counts
    into ``path`` between RECORD_BEGIN and RECORD_END: the block an earlier pass wrote is
    replaced, the rest of the file kept; appended when the file has none (created if
    missing)."""
    import shlex
    import time

    cfg, w, est = summary["config"], summary["wall_time_s"], summary["full_size_estimate"]
    args = " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    versions = sorted({v for vs in summary["code_versions"].values() for v in vs})
    block = "\n".join(
        [
            RECORD_BEGIN,
            "",
            f"**Wall time of the last recorded invocation: {w['total'] / 60:.1f} min** "
            f"({time.strftime('%Y-%m-%d', time.gmtime())}, `nbo-reproduce {args}`; "
            f"{cfg['engine']}): "
            + ", ".join(f"{k} {v / 60:.1f} min" for k, v in w.items() if k != "total")
            + f". Studies {', '.join(cfg['studies'])}; runs per kind {_fmt(cfg['runs'])}; "
            f"runs computed {_fmt(summary['runs_computed'])}, reused "
            f"{_fmt(summary['runs_reused'])}; code {', '.join(versions) or '-'}. "
            + run_time_sentence(summary["run_time"])
            + " A runs-scale 1 pass of these studies, estimated from their runs' wall times: "
            f"{est['wall_hours_with_workers'] * 60:.0f} min with {est['workers']} workers "
            f"({est['serial_hours'] * 60:.0f} min serial).",
            "",
            RECORD_END,
        ]
    )
    text = path.read_text() if path.exists() else ""
    if RECORD_BEGIN in text and RECORD_END in text:
        head, rest = text.split(RECORD_BEGIN, 1)
        tail = rest.split(RECORD_END, 1)[1]
        text = head + block + tail
    else:
        text = text.rstrip("\n") + ("\n\n" if text else "") + block + "\n"
    path.write_text(text)
    return path
