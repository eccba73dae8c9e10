"""The paper's section 6 in numbers: the betas it studies, its run counts and horizon, the
scenes and their study names, the two objectives compared, the metrics read, and the
overrides of each kind of cell (nbo at a beta, greedy, fixed, centralized).

Choices the paper does not state: beta = 1 for Figs 6-9 (the scene of Fig 1); 50 runs for
Fig 9; 20 runs per trade-off and sensitivity point, per cell of the network study (the
question the paper leaves open), per point of the objective study's fronts and per cell
of the sensing and scaling studies.
"""

from __future__ import annotations

from pathlib import Path

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
BETAS = (1, 50, 100)
TRADEOFF_BETAS = (0, 0.5, 1, 2, 5, 10, 20, 30, 50, 70, 100, 200)
SENS_BETAS = (1, 100)
PAPER = {
    "runs_beta": 50,
    "runs_greedy": 200,
    "runs_fixed": 50,
    "runs_central": 50,
    "runs_tradeoff": 20,  # not the paper's: per trade-off point
    "runs_sens": 20,  # not the paper's: per sensitivity cell
    "runs_network": 20,  # not the paper's: per cell of the delayed / lost messages study
    "runs_objectives": 20,  # not the paper's: per point of the objective study's fronts
    "runs_budget": 20,  # not the paper's: per budget of the comm-budget study
    "runs_fig9": 50,  # per cell of the Fig 9 window study (as the paper's Fig 9)
    "runs_sensing": 20,  # not the paper's: per cell of the sensing study
    "runs_scaling": 20,  # not the paper's: per cell of the scaling study
    "H": 6,
}
STUDIES = (
    "trajectories",
    "paper",
    "tradeoff",
    "sensitivity",
    "network",
    "objectives",
    "budget",
    "fig9",
    "sensing",
    "scaling",
)
STUDY_NAMES = {  # scene -> the name of its Monte Carlo study (results in OUT/<scene>)
    "two_uav": "paper_two_uav",
    "three_uav": "paper_three_uav",
    "two_uav_far_start": "paper_two_uav_far_start",
}
OBJECTIVES = {"shipped": "shipped objective (with the ECTG)", "none": "Eq. 6 (ECTG none)"}
ERR, COMM, DIST = "avg_location_error", "avg_comm_cost", "avg_target_uav_distance"


def nbo(beta: float, ectg: str = "shipped") -> dict:
    """A cell's overrides: nbo at ``beta``; the shipped objective unless ``ectg`` says so."""
    over = {"policy": "nbo", "planner.beta": float(beta)}
    if ectg != "shipped":
        over["planner.ectg"] = ectg
    return over


GREEDY, FIXED, CENTRAL = {"policy": "greedy"}, {"policy": "fixed"}, {"policy": "centralized"}
REFERENCES = {"greedy": GREEDY, "fixed": FIXED, "centralized": CENTRAL}
