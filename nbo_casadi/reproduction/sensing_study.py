"""The sensing study: the method with a sensor that sees only so far, misses and reports false
alarms (docs/model.md, 4a, 7a, 9a), and what the sensing-aware plan pays.

Three one-at-a-time axes about a base sensor (SENSING_BASE: ground range R_max 350 m,
pd0 0.9, no clutter): the maximum range R_max (``sensor.max_range``), the detection
probability pd0 (``sensor.detection_probability``) and the clutter rate lambda
(``sensor.clutter_rate``, false alarms per scan). Each value is a cell on two_uav and
three_uav for nbo at beta = 1 that books Pd and, with clutter, q2 (``planner.sensing_aware``,
the default), nbo that books every update in full (unaware), greedy and fixed; and the ideal
sensor (every target measured, labelled) of the same policies beside them, the cells the
other studies share. All on paired seeds (run i of every cell has the same seed). The
statistics read from them: per cell the mean error, GOSPA and comm, the missed detections,
false alarms and track swaps; the error relative to the ideal sensor; the paired difference
aware - unaware, and aware nbo against greedy and fixed.
"""

from __future__ import annotations

import math
from pathlib import Path

from .network_study import _paired_difference, _paired_table
from .paper import COMM, ERR, FIXED, GREEDY, nbo
from .stats import CellRecords, mean, mean_sem, tradeoff_point, values

SENSING_SCENES = ("two_uav", "three_uav")
SENSING_BETA = 1.0  # nbo's beta in every cell (the paper's Figs 4-9 scene beta)
POLICIES = ("nbo aware", "nbo unaware", "greedy", "fixed")
RANGE, PD, CLUTTER = "sensor.max_range", "sensor.detection_probability", "sensor.clutter_rate"
SENSING_BASE = {RANGE: 350.0, PD: 0.9, CLUTTER: 0.0}
SENSING_AXES = {  # key -> its values; the others at SENSING_BASE
    RANGE: (250.0, 350.0, 500.0),
    PD: (0.5, 0.7, 0.9),
    CLUTTER: (0.0, 1.0, 4.0),
}
AXIS_LABELS = {
    RANGE: "max range R_max [m]",
    PD: "detection probability pd0",
    CLUTTER: "clutter rate lambda [false alarms / scan]",
}
GOSPA, MISSED, FALSE, SWAPS = "avg_gospa", "missed_detections", "false_alarms", "track_swaps"


def sensor_overrides(key: str | None, value: float | None = None) -> dict:
    """The sensor of a point of axis ``key`` at ``value`` (the others at SENSING_BASE); None:
    the ideal sensor (no overrides). A zero clutter rate is left out (it is the default), so
    the axes' shared point is one cell."""
    if key is None:
        return {}
    over = {**SENSING_BASE, key: float(value)}
    return {k: v for k, v in over.items() if not (k == CLUTTER and v == 0.0)}


def policy_cell(policy: str, sensor: dict) -> dict | None:
    """A cell's overrides: ``policy`` with ``sensor``; None for "nbo unaware" with the ideal
    sensor (there it is nbo)."""
    if policy == "nbo unaware" and not sensor:
        return None
    base = {"fixed": FIXED, "greedy": GREEDY}.get(policy) or nbo(SENSING_BETA)
    aware = {"planner.sensing_aware": False} if policy == "nbo unaware" else {}
    return {**base, **sensor, **aware}


def sensor_points() -> list[tuple[str | None, float | None]]:
    """Every (axis, value) of the study, the ideal sensor (None, None) first; the base
    sensor appears once per axis (the same cell)."""
    return [(None, None)] + [(k, v) for k, vals in SENSING_AXES.items() for v in vals]


def sensing_cells() -> list[dict]:
    """Every cell's overrides the study needs (on each of SENSING_SCENES), without repeats."""
    cells, seen = [], set()
    for key, value in sensor_points():
        for policy in POLICIES:
            over = policy_cell(policy, sensor_overrides(key, value))
            if over is not None and tuple(sorted(over.items())) not in seen:
                seen.add(tuple(sorted(over.items())))
                cells.append(over)
    return cells


def _point(recs: list[dict]) -> dict:
    """Mean error, GOSPA and comm with their SEM, and the mean detection counts."""
    gospa, gospa_sem = mean_sem(values(recs, GOSPA))

    def count(metric):
        v = [r["metrics"].get(metric, 0) for r in recs if r["status"] == "ok"]
        return mean_sem(v)[0]

    return {
        **tradeoff_point(recs),
        "gospa": gospa,
        "gospa_sem": gospa_sem,
        "missed": count(MISSED),
        "false_alarms": count(FALSE),
        "swaps": count(SWAPS),
    }


def _paired3(a: list[dict], b: list[dict]) -> dict:
    """The paired differences a - b of the error, the GOSPA and the comm cost."""
    return {
        "error": _paired_difference(a, b, ERR),
        "gospa": _paired_difference(a, b, GOSPA),
        "comm": _paired_difference(a, b, COMM),
    }


def sensing_results(cell: CellRecords, runs: int) -> dict:
    """The study's numbers per scene over the first ``runs`` runs of each cell: per axis the
    rows of each policy and value (means with SEM, detection counts, the error relative to
    the policy's ideal-sensor error), awareness (aware - unaware, paired) and aware nbo
    against greedy and fixed (paired); and the ideal sensor's row per policy."""
    out = {"runs": runs, "beta": SENSING_BETA, "base": dict(SENSING_BASE), "scenes": {}}
    for scene in SENSING_SCENES:
        ideal = {p: cell(scene, policy_cell(p, {}), runs) for p in POLICIES if p != "nbo unaware"}
        ideal["nbo unaware"] = ideal["nbo aware"]
        res = {"ideal": [{"policy": p, **_point(r)} for p, r in ideal.items() if r is not None]}
        res["axes"] = {}
        for key, vals in SENSING_AXES.items():
            rows, awareness, versus = [], [], []
            for v in vals:
                sensor = sensor_overrides(key, v)
                recs = {p: cell(scene, policy_cell(p, sensor), runs) for p in POLICIES}
                for p, r in recs.items():
                    if r is None:
                        continue
                    base = ideal.get(p)
                    point = _point(r)
                    point["error_vs_ideal"] = (
                        point["error"] / mean(base, ERR) - 1.0 if base else float("nan")
                    )
                    rows.append({"policy": p, "value": v, **point})
                if recs["nbo aware"] is None:
                    continue
                if recs["nbo unaware"] is not None:
                    awareness.append(
                        {"value": v, **_paired3(recs["nbo aware"], recs["nbo unaware"])}
                    )
                for ref in ("greedy", "fixed"):
                    if recs[ref] is not None:
                        versus.append(
                            {"value": v, "against": ref, **_paired3(recs["nbo aware"], recs[ref])}
                        )
            res["axes"][key] = {"rows": rows, "awareness": awareness, "versus": versus}
        out["scenes"][scene] = res
    return out


# ----- figures ---------------------------------------------------------------------------------
_COLORS = {"nbo aware": "C0", "nbo unaware": "C1", "greedy": "C3", "fixed": "C2"}
_METRICS = (
    ("error", "mean location error [m^2]"),
    ("gospa", "mean GOSPA [m]"),
    ("comm", "mean communication cost"),
)


def sensing_figures(results: dict, out: Path, small: Path | None) -> dict[str, Path]:
    """Per scene: error (log scale), GOSPA and comm cost (rows) against max range, pd0 and
    the clutter rate (columns), a line per policy with SEM bars, the ideal sensor dotted."""
    from .figures import _nan0, _plt, save

    plt = _plt()
    figs = {}
    for scene, res in results["scenes"].items():
        fig, axes = plt.subplots(3, 3, figsize=(13.0, 10.0), sharex="col")
        ideal = {r["policy"]: r for r in res["ideal"]}
        for j, key in enumerate(SENSING_AXES):
            for policy in POLICIES:
                rows = sorted(
                    (r for r in res["axes"][key]["rows"] if r["policy"] == policy),
                    key=lambda r: r["value"],
                )
                for i, (metric, _) in enumerate(_METRICS):
                    ax = axes[i, j]
                    ax.errorbar(
                        [r["value"] for r in rows],
                        [r[metric] for r in rows],
                        yerr=[_nan0(r[f"{metric}_sem"]) for r in rows],
                        fmt="o-",
                        color=_COLORS[policy],
                        ms=3,
                        lw=1.1,
                        capsize=2,
                        label=policy,
                    )
                    ref = ideal.get(policy)
                    if ref is not None and math.isfinite(ref[metric]) and policy != "nbo unaware":
                        ax.axhline(ref[metric], color=_COLORS[policy], ls=":", lw=0.9)
            axes[-1, j].set_xlabel(AXIS_LABELS[key])
            axes[-1, j].set_xticks(SENSING_AXES[key])
        for i, (_, label) in enumerate(_METRICS):
            axes[i, 0].set_ylabel(label)
        for ax in axes[0]:  # a lost track's error is orders above the others'
            if any(y > 0 for line in ax.get_lines() for y in line.get_ydata()):
                ax.set_yscale("log")  # (a panel with no cell run yet stays linear)

        for ax in axes.flat:
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize=8, loc="best")
        base = results["base"]
        fig.suptitle(
            f"{scene}: limited range, missed detections, clutter (nbo at beta = "
            f"{results['beta']:g}; base R_max {base[RANGE]:g} m, pd0 {base[PD]:g}, lambda "
            f"{base[CLUTTER]:g})\n{results['runs']} paired runs per point, SEM bars; dotted: "
            "the ideal sensor; error on a log scale"
        )
        fig.tight_layout()
        figs[f"sensing_{scene}"] = save(fig, out / f"sensing_{scene}.png", small)
    return figs


# ----- summary ---------------------------------------------------------------------------------
def sensing_markdown(results: dict, fmt) -> list[str]:
    """The study's section of ``summary.md`` (``fmt``: the summary's number format)."""
    base = results["base"]
    lines = [
        "## Limited range, missed detections, clutter",
        "",
        f"nbo at beta = {results['beta']:g} that books Pd and q2 (aware), nbo that books every "
        "update in full (unaware), greedy and fixed; one axis at a time about R_max "
        f"{base[RANGE]:g} m, pd0 {base[PD]:g}, lambda {base[CLUTTER]:g}; "
        f"{results['runs']} paired runs per cell. 'vs ideal': the error relative to the same "
        "policy with the ideal sensor. Missed, false and swaps: per run. Paired differences "
        "are means over seeds with their SEM; 'lower' is the share of seeds where the first "
        "is lower.",
        "",
    ]
    for scene, res in results["scenes"].items():
        lines += [f"### {scene}", "", "Ideal sensor:", ""]
        lines += [
            "| policy | runs | error (SEM) | GOSPA (SEM) | comm (SEM) |",
            "| --- | --- | --- | --- | --- |",
        ]
        for r in res["ideal"]:
            if r["policy"] == "nbo unaware":
                continue
            lines.append(
                f"| {r['policy']} | {r['runs']} | {fmt(r['error'])} ({fmt(r['error_sem'])}) | "
                f"{fmt(r['gospa'])} ({fmt(r['gospa_sem'])}) | "
                f"{fmt(r['comm'], 3)} ({fmt(r['comm_sem'], 3)}) |"
            )
        for key, ax in res["axes"].items():
            lines += [
                "",
                f"{AXIS_LABELS[key]}:",
                "",
                "| policy | value | runs | error (SEM) | vs ideal | GOSPA (SEM) | comm (SEM) | "
                "missed | false | swaps |",
                "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
            ]
            for r in sorted(ax["rows"], key=lambda r: (POLICIES.index(r["policy"]), r["value"])):
                lines.append(
                    f"| {r['policy']} | {r['value']:g} | {r['runs']} | {fmt(r['error'])} "
                    f"({fmt(r['error_sem'])}) | {100 * r['error_vs_ideal']:+.1f} % | "
                    f"{fmt(r['gospa'])} ({fmt(r['gospa_sem'])}) | {fmt(r['comm'], 3)} "
                    f"({fmt(r['comm_sem'], 3)}) | {fmt(r['missed'], 1)} | "
                    f"{fmt(r['false_alarms'], 1)} | {fmt(r['swaps'], 1)} |"
                )
            lines += _paired_table(
                "Awareness, aware - unaware (paired):",
                ["value"],
                [([f"{a['value']:g}"], a) for a in ax["awareness"]],
                fmt,
            )
            lines += _paired_table(
                "nbo (aware) against the references (paired):",
                ["value", "against"],
                [([f"{v['value']:g}", v["against"]], v) for v in ax["versus"]],
                fmt,
            )
        lines.append("")
    return lines
