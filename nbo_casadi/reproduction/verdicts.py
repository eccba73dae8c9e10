"""The verdicts of a pass: on each claim the paper's section 6 makes (reproduced, partly,
or not), on the targets the shipped objective is held to (PASS/FAIL, under both objectives
where they apply), and per sensitivity variant, each with the numbers it rests on."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..montecarlo import Study, StudyOutcome, summarize_cells
from .paper import BETAS, CENTRAL, COMM, DIST, ERR, FIXED, GREEDY, OBJECTIVES, nbo
from .plan import cell_key, sensitivity_variants
from .stats import CellRecords, mean, ok, paired, paired_fraction_lower, pass_fail, ratio

SENS_VERDICTS = {
    "beta_up": "beta 1 -> 100: error up and comm down",
    "nbo1_le_greedy": "nbo (beta 1) error <= greedy's",
    "nbo100_le_greedy": "nbo (beta 100) error <= greedy's",
    "nbo1_le_0.4_greedy": "nbo (beta 1) error <= 0.4 x greedy's",
    "dist100_le_2x": "beta 100: target-to-nearest-UAV distance <= 2 x beta 1's, on average "
    "and on >= 90 % of the paired seeds",
}


def verdict(ok_parts: list[bool]) -> str:
    """'reproduced' if every part holds, 'partly reproduced' if some do."""
    if all(ok_parts):
        return "reproduced"
    if any(ok_parts):
        return "partly reproduced"
    return "not reproduced"


def paper_claims(
    cell: CellRecords,
    n: dict[str, int],
    common: dict,
    studies: dict[str, Study],
    outcomes: dict[str, StudyOutcome],
) -> list[dict]:
    """A verdict with its numbers on each claim of the paper's section 6 (Figs 4, 5, 8, 9,
    its decision time) and on centralized vs decentralized nbo."""
    n50, n200, nfix, ncen = n["runs_beta"], n["runs_greedy"], n["runs_fixed"], n["runs_central"]
    claims = []
    beta_cells = {b: cell("two_uav", nbo(b), n50) for b in BETAS}
    e = {b: mean(beta_cells[b], ERR) for b in BETAS}
    c = {b: mean(beta_cells[b], COMM) for b in BETAS}
    err_up = e[1] <= e[50] <= e[100]
    comm_down = c[1] >= c[50] >= c[100]
    claims.append(
        {
            "claim": "beta up -> location error up, comm cost down (Figs 4, 5)",
            "verdict": verdict([err_up, comm_down]),
            "numbers": {
                "runs_per_beta": {b: len(ok(beta_cells[b])) for b in BETAS},
                "mean_location_error": e,
                "mean_comm_cost": c,
                "error_nondecreasing": err_up,
                "comm_nonincreasing": comm_down,
            },
        }
    )
    nbo1, greedy = cell("two_uav", nbo(1), n200), cell("two_uav", GREEDY, n200)
    eg, en = mean(greedy, ERR), mean(nbo1, ERR)
    r = ratio(eg, en)
    claims.append(
        {
            "claim": "Dec-POMDP vs greedy: about 3x smaller average location error (Fig 8)",
            "verdict": "reproduced"
            if r >= 2.5
            else ("partly reproduced (nbo better, by less)" if r > 1.0 else "not reproduced"),
            "numbers": {
                "runs": {"nbo": len(ok(nbo1)), "greedy": len(ok(greedy))},
                "mean_location_error": {"nbo": en, "greedy": eg},
                "ratio_greedy_over_nbo": r,
                "paired_fraction_nbo_better": paired_fraction_lower(nbo1, greedy, ERR),
            },
        }
    )
    fixed = cell("three_uav", FIXED, nfix)

    def fig9_claim(claim: str, opt_records: list, name: str) -> dict:
        """Fixed comm slightly better error, optimised comm (``name``) at most half the cost."""
        ef, eo = mean(fixed, ERR), mean(opt_records, ERR)
        cf, co = mean(fixed, COMM), mean(opt_records, COMM)
        slightly, much = ef <= eo, co <= 0.5 * cf
        return {
            "claim": claim,
            "verdict": verdict([slightly, much]),
            "numbers": {
                "runs": {"fixed": len(ok(fixed)), name: len(ok(opt_records))},
                "mean_location_error": {"fixed": ef, name: eo},
                "error_ratio_nbo_over_fixed": ratio(eo, ef),
                "mean_comm_cost": {"fixed": cf, name: co},
                "comm_ratio_nbo_over_fixed": ratio(co, cf),
                "fixed_error_not_worse": slightly,
                "nbo_comm_at_most_half": much,
            },
        }

    claims.append(
        fig9_claim(
            "3 UAVs: fixed comm slightly better error, optimised comm much lower comm cost (Fig 9)",
            cell("three_uav", nbo(1), nfix),
            "nbo",
        )
    )
    claims.append(
        fig9_claim(
            "the same Fig 9 claim with optimised comm at beta = 50 (the paper does not state "
            "its beta for Fig 9)",
            cell("three_uav", nbo(50), nfix),
            "nbo_beta50",
        )
    )

    def t_median(scene):
        study = studies[scene]
        rows = summarize_cells(outcomes[scene].records, [cl.name for cl in study.cells])
        name = next(
            cl.name for cl in study.cells if cell_key(dict(cl.overrides)) == cell_key(nbo(1))
        )
        return next(r for r in rows if r["cell"] == name)["decision_time_median"]

    claims.append(
        {
            "claim": "5.2 s per UAV per decision, H = 6, MATLAB fmincon, Intel i7-860",
            "verdict": "measured (different hardware and solver: not a reproduction target)",
            "numbers": {
                "horizon": common["planner.horizon"],
                "median_decision_time_two_uav_nbo_s": t_median("two_uav"),
                "median_decision_time_three_uav_nbo_s": t_median("three_uav"),
                "note": "decisions ran concurrently with --workers processes on a shared machine",
            },
        }
    )
    central, nbo_c = cell("two_uav", CENTRAL, ncen), cell("two_uav", nbo(1), ncen)
    ecn, ecd = mean(central, ERR), mean(nbo_c, ERR)
    claims.append(
        {
            "claim": "beyond the paper: centralized NBO (upper reference) <= decentralized error",
            "verdict": "as expected" if ecn <= ecd else "not as expected",
            "numbers": {
                "runs": {"centralized": len(ok(central)), "nbo": len(ok(nbo_c))},
                "mean_location_error": {"centralized": ecn, "nbo": ecd},
                "ratio_nbo_over_centralized": ratio(ecd, ecn),
            },
        }
    )
    return claims


def distance_within_2x(r1: list[dict], r100: list[dict]) -> tuple[bool, dict]:
    """The distance target on paired runs: beta 100's mean target-to-nearest-UAV distance at
    most 2 x beta 1's, on average and on >= 90 % of the seeds both cells ran."""
    d1, d100 = paired(r1, r100, DIST)
    m1 = float(np.mean(d1)) if d1.size else float("nan")
    m100 = float(np.mean(d100)) if d1.size else float("nan")
    frac = float(np.mean(d100 <= 2 * d1)) if d1.size else float("nan")
    return m100 <= 2 * m1 and frac >= 0.9, {
        "mean_target_uav_distance": {1: m1, 100: m100},
        "ratio_100_over_1": ratio(m100, m1),
        "paired_fraction_within_2x": frac,
        "paired_runs": int(d1.size),
    }


def reproduction_targets(cell: CellRecords, n: dict[str, int]) -> list[dict]:
    """PASS/FAIL on each target of the paper study the shipped objective is held to, with
    the same target on the Eq. 6 cells beside it where those cells exist."""
    n50, n200, ncen = n["runs_beta"], n["runs_greedy"], n["runs_central"]
    greedy50 = cell("two_uav", GREEDY, n50)
    targets = []

    def per_objective(name: str, fn: Callable[[str], tuple[bool, dict]]) -> None:
        out = {"target": name, "by_objective": {}}
        for ectg in OBJECTIVES:
            passed, numbers = fn(ectg)
            out["by_objective"][ectg] = {"status": pass_fail(passed), "numbers": numbers}
        out["status"] = out["by_objective"]["shipped"]["status"]
        targets.append(out)

    def monotone(ectg):
        e = {b: mean(cell("two_uav", nbo(b, ectg), n50), ERR) for b in BETAS}
        c = {b: mean(cell("two_uav", nbo(b, ectg), n50), COMM) for b in BETAS}
        up, down = e[1] < e[50] < e[100], c[1] > c[50] > c[100]
        return up and down, {
            "mean_location_error": e,
            "mean_comm_cost": c,
            "error_strictly_up": up,
            "comm_strictly_down": down,
        }

    per_objective(
        "beta 1 -> 50 -> 100: mean error strictly up and mean comm strictly down", monotone
    )

    def below_greedy(ectg):
        eg = mean(greedy50, ERR)
        e = {b: mean(cell("two_uav", nbo(b, ectg), n50), ERR) for b in BETAS}
        return all(v <= eg for v in e.values()), {
            "mean_location_error_nbo": e,
            "mean_location_error_greedy": eg,
            "runs": n50,
        }

    per_objective("nbo mean error <= greedy's at every beta in {1, 50, 100}", below_greedy)

    def forty_percent(ectg):
        runs = n200 if ectg == "shipped" else n50  # Eq. 6 has the beta cells' runs only
        en = mean(cell("two_uav", nbo(1, ectg), runs), ERR)
        eg = mean(cell("two_uav", GREEDY, runs), ERR)
        return en <= 0.4 * eg, {
            "mean_location_error": {"nbo": en, "greedy": eg},
            "ratio_nbo_over_greedy": ratio(en, eg),
            "runs": runs,
        }

    per_objective("beta 1: nbo mean error <= 0.4 x greedy's", forty_percent)

    def distance(ectg):
        return distance_within_2x(
            cell("two_uav", nbo(1, ectg), n50), cell("two_uav", nbo(100, ectg), n50)
        )

    per_objective(
        "beta 100: mean target-to-nearest-UAV distance <= 2 x beta 1's, on average and on "
        ">= 90 % of the paired seeds",
        distance,
    )
    en = mean(cell("two_uav", nbo(1), ncen), ERR)
    ec = mean(cell("two_uav", CENTRAL, ncen), ERR)
    targets.append(
        {
            "target": "beta 1: decentralized nbo mean error within 25 % of centralized's",
            "status": pass_fail(en <= 1.25 * ec),
            "by_objective": {
                "shipped": {
                    "status": pass_fail(en <= 1.25 * ec),
                    "numbers": {
                        "mean_location_error": {"nbo": en, "centralized": ec},
                        "ratio_nbo_over_centralized": ratio(en, ec),
                        "runs": ncen,
                    },
                }
            },
        }
    )
    return targets


def fig9_tradeoff_target(curve: dict) -> dict:
    """A beta where nbo has <= half of fixed's comm cost and <= 1.1 x its error (three_uav)."""
    fixed = curve["references"]["fixed"]
    good = [
        p["beta"]
        for p in curve["nbo"]
        if p["comm"] <= 0.5 * fixed["comm"] and p["error"] <= 1.1 * fixed["error"]
    ]
    status = pass_fail(bool(good))
    return {
        "target": "Fig 9 trade-off (three_uav curve): a beta where nbo has <= 0.5 x fixed's "
        "comm cost and <= 1.1 x its error",
        "status": status,
        "by_objective": {
            "shipped": {
                "status": status,
                "numbers": {
                    "betas_satisfying": good,
                    "fixed": {"error": fixed["error"], "comm": fixed["comm"]},
                    "nbo_error_ratio_by_beta": {
                        p["beta"]: ratio(p["error"], fixed["error"]) for p in curve["nbo"]
                    },
                    "nbo_comm_ratio_by_beta": {
                        p["beta"]: ratio(p["comm"], fixed["comm"]) for p in curve["nbo"]
                    },
                    "runs": curve["runs"],
                },
            }
        },
    }


def sensitivity_table(cell: CellRecords, runs: int, base_steps: int) -> dict:
    """The verdicts of ``SENS_VERDICTS`` on the baseline and on each sensitivity variant
    (``runs`` paired runs per cell), with the numbers, and which verdicts each variant moves
    from the baseline's."""
    variants = [
        {"name": "baseline", "what": "scenarios/two_uav.yaml", "base": None, "alt": None}
    ] + sensitivity_variants(base_steps)
    rows = []
    for v in variants:
        scene, extra = v.get("scene", "two_uav"), v.get("over", {})
        r1 = cell(scene, {**nbo(1), **extra}, runs)
        r100 = cell(scene, {**nbo(100), **extra}, runs)
        rg = cell(scene, {**GREEDY, **extra}, runs)
        e1, e100, eg = mean(r1, ERR), mean(r100, ERR), mean(rg, ERR)
        c1, c100 = mean(r1, COMM), mean(r100, COMM)
        verdicts = {
            "beta_up": e100 > e1 and c100 < c1,
            "nbo1_le_greedy": e1 <= eg,
            "nbo100_le_greedy": e100 <= eg,
            "nbo1_le_0.4_greedy": e1 <= 0.4 * eg,
            "dist100_le_2x": distance_within_2x(r1, r100)[0],
        }
        rows.append(
            {
                "variant": v["name"],
                "what": v["what"],
                "base": v["base"],
                "alt": v["alt"],
                "runs": {"nbo1": len(ok(r1)), "nbo100": len(ok(r100)), "greedy": len(ok(rg))},
                "error": {"nbo1": e1, "nbo100": e100, "greedy": eg},
                "comm": {"nbo1": c1, "nbo100": c100},
                "distance": {"nbo1": mean(r1, DIST), "nbo100": mean(r100, DIST)},
                "ratio_nbo1_over_greedy": ratio(e1, eg),
                "ratio_nbo100_over_greedy": ratio(e100, eg),
                "verdicts": verdicts,
            }
        )
    base = rows[0]["verdicts"]
    for row in rows:
        row["moved"] = [k for k, val in row["verdicts"].items() if val != base[k]]
    return {"runs": runs, "verdicts": SENS_VERDICTS, "rows": rows}
