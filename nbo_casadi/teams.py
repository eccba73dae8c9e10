"""Generated team scenes: N UAVs abreast and M targets in a row ahead of them, for the
scaling study (``nbo-reproduce --only scaling``) and the benchmark's team rows.

UAV j starts at ``(UAV_SPACING (j - (N - 1) / 2), UAV_Y)`` at 20 m/s heading north; target m
at ``(TARGET_SPACING (m - (M - 1) / 2), 0)`` moving at ``(-3, 3)`` m/s for even m and
``(3, 3)`` for odd m, so neighbouring targets part. Everything else is two_uav's (the paper's
Fig 1 scene), with L = 1 and the fast search as shipped there. ``scenarios/team_<N>.yaml``
are these scenes for N = M written out (:func:`team_yaml`; a test keeps them equal), with
shared plans above SHARED_ABOVE UAVs, where the joint NLP is too large to build.
"""

from __future__ import annotations

import re
from pathlib import Path

from .scenario import Scenario, load_scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
UAV_SPACING = 150.0  # m between neighbouring UAVs at the start
TARGET_SPACING = 120.0  # m between neighbouring targets at the start
UAV_Y = -300.0  # m: the UAVs' start line, 300 m south of the targets'
TEAM_STEPS = 20  # a team scene's run length
SHARED_ABOVE = 16  # larger teams' YAML plans with shared plans (the joint NLP is refused there)


def team_layout(n_uavs: int, n_targets: int) -> tuple[list[dict], list[dict]]:
    """The ``uavs`` and ``targets`` lists of the module docstring's scene."""
    uavs = [
        {"x": UAV_SPACING * (j - (n_uavs - 1) / 2), "y": UAV_Y, "speed": 20.0, "heading_deg": 90.0}
        for j in range(n_uavs)
    ]
    targets = [
        {
            "x": TARGET_SPACING * (m - (n_targets - 1) / 2),
            "y": 0.0,
            "vx": 3.0 if m % 2 else -3.0,
            "vy": 3.0,
        }
        for m in range(n_targets)
    ]
    return uavs, targets


def team_scenario(n_uavs: int, n_targets: int, overrides: dict | None = None) -> Scenario:
    """The team scene of ``n_uavs`` UAVs and ``n_targets`` targets, with ``overrides``."""
    base = load_scenario(SCENARIOS / "two_uav.yaml").to_dict()
    base["uavs"], base["targets"] = team_layout(n_uavs, n_targets)
    base["n_uavs"], base["n_targets"] = n_uavs, n_targets
    base["steps"] = TEAM_STEPS
    base["description"] = description(n_uavs, n_targets)
    base["name"] = name = f"team_{n_uavs}" if n_uavs == n_targets else f"team_{n_uavs}x{n_targets}"
    return parse_scenario(base, name, overrides or {})


def description(n_uavs: int, n_targets: int) -> str:
    """A team scene's description."""
    return f"{n_uavs} UAVs track {n_targets} targets (a generated team scene)"


def _flow(d: dict) -> str:
    return "{" + ", ".join(f"{k}: {v!r}" for k, v in d.items()) + "}"


def team_yaml(n: int) -> str:
    """``scenarios/team_<n>.yaml``: two_uav.yaml's text with the team's name, description,
    run length, counts and the lists of :func:`team_layout` (N = M = n)."""
    text = (SCENARIOS / "two_uav.yaml").read_text()
    uavs, targets = team_layout(n, n)
    head = (
        f"# A generated team scene (nbo_casadi/teams.py): {n} UAVs abreast {UAV_SPACING:g} m "
        f"apart, {n} targets\n# in a row {TARGET_SPACING:g} m apart ahead of them, neighbours "
        "parting; the rest is two_uav's.\n"
    )
    text = head + text[text.index("name:") :]
    subs = {
        r"^name: .*$": f"name: team_{n}",
        r"^description: .*$": f'description: "{description(n, n)}"',
        r"^steps: +\d+": f"steps: {TEAM_STEPS}",
        r"^n_uavs: +\d+": f"n_uavs: {n}",
        r"^n_targets: +\d+": f"n_targets: {n}",
    }
    for pattern, new in subs.items():
        text, count = re.subn(pattern, new, text, count=1, flags=re.M)
        assert count == 1, pattern
    if n > SHARED_ABOVE:
        text, count = re.subn(
            r"^(  max_solves: .*\n)",
            r"\1  coordination: shared     # joint (the default) is refused at this size\n",
            text,
            count=1,
            flags=re.M,
        )
        assert count == 1, "max_solves"
    for key, items in (("uavs", uavs), ("targets", targets)):
        block = re.compile(rf"^{key}:[^\n]*\n(?:  - [^\n]*\n)+", re.M)
        lines = "".join(f"  - {_flow(item)}\n" for item in items)
        text, count = block.subn(lambda m, k=key, ls=lines: f"{k}:\n{ls}", text, count=1)
        assert count == 1, key
    return text


if __name__ == "__main__":  # python -m nbo_casadi.teams: write scenarios/team_<n>.yaml
    import sys

    for n in [int(a) for a in sys.argv[1:]] or [2, 4, 8, 16, 32]:
        (SCENARIOS / f"team_{n}.yaml").write_text(team_yaml(n))
