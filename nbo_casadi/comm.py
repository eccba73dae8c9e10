"""An agent's comm decisions (docs/model.md, 10) and their encoding as NLP parameters.

At each plan step k the agent sends nothing or one message (g, lag): the observation
generated ``lag`` steps before that step, to UAV g over the relay path Dijkstra finds at the
planned positions (``nbo_casadi.network``). A comm sequence is a tuple of H decisions;
:class:`CommParams` is a sequence as the NLP's ``comm_w``, ``link_use`` and ``no_path``
parameters (:class:`nbo_casadi.nbo.NBOProblem` packs them into p).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from typing import Protocol

import numpy as np

from .network import pair_index, path_links, relay_paths


class PlanShape(Protocol):
    """The sizes a comm sequence is encoded over (:class:`nbo_casadi.nbo.ProblemStructure`
    has them): H plan steps, N UAVs, history L, and N (N - 1) / 2 UAV pairs."""

    @property
    def horizon(self) -> int: ...
    @property
    def n_uavs(self) -> int: ...
    @property
    def history(self) -> int: ...
    @property
    def n_pairs(self) -> int: ...


# a comm decision: None (send nothing) or (g, lag), and a sequence of H of them
CommDecision = tuple[int, int] | None
CommSequence = tuple[CommDecision, ...]


@dataclass(frozen=True)
class CommParams:
    """A comm sequence encoded as NLP parameters: w_k[g, lag] one-hot per step, the relay
    links its path uses, and 1 where its message has no path."""

    weights: np.ndarray  # (H, N, L+1)
    link_use: np.ndarray  # (H, n_pairs)
    no_path: np.ndarray  # (H,)

    @staticmethod
    def none(structure: PlanShape) -> CommParams:
        s = structure
        return CommParams(
            np.zeros((s.horizon, s.n_uavs, s.history + 1)),
            np.zeros((s.horizon, s.n_pairs)),
            np.zeros(s.horizon),
        )


def comm_options(agent: int, n_uavs: int, history: int, step: int, k: int) -> list[CommDecision]:
    """Agent's options at plan step k of a plan made at ``step``: none, or (g, lag) for every
    other UAV g and lag 0..L whose observation exists (step + k - lag >= 0)."""
    return [None] + [
        (g, lag)
        for g in range(n_uavs)
        if g != agent
        for lag in range(history + 1)
        if step + k - lag >= 0
    ]


def comm_sequences(agent: int, structure: PlanShape, step: int) -> list[CommSequence]:
    """Every comm sequence over the horizon: (1 + (N-1)(L+1))^H of them (fewer at the start)."""
    s = structure
    return list(
        product(*[comm_options(agent, s.n_uavs, s.history, step, k) for k in range(s.horizon)])
    )


def plan_paths(positions: np.ndarray, comm_range: float, agent: int) -> list[dict[int, list[int]]]:
    """Relay paths from ``agent`` to every reachable UAV at plan nodes 0..H-1 (where the
    messages of plan steps 0..H-1 travel), from positions (H+1, N, 2): one Dijkstra a node."""
    return [relay_paths(positions[k], comm_range, agent) for k in range(len(positions) - 1)]


def encode_comm(
    structure: PlanShape,
    agent: int,
    sequence: CommSequence,
    positions: np.ndarray,
    comm_range: float,
    paths: list[dict[int, list[int]]] | None = None,
) -> CommParams:
    """Parameters for ``sequence``, relay paths fixed by Dijkstra at ``positions`` (H+1, N, 2)
    (or given as :func:`plan_paths` of them, to encode many sequences at one set of positions).

    A message with no path at its step books no benefit and costs ``no_path_cost``."""
    cp = CommParams.none(structure)
    pairs = pair_index(structure.n_uavs)
    for k, decision in enumerate(sequence):
        if decision is None:
            continue
        g, lag = decision
        reachable = paths[k] if paths is not None else relay_paths(positions[k], comm_range, agent)
        path = reachable.get(g)
        if path is None:
            cp.no_path[k] = 1.0
            continue
        cp.weights[k, g, lag] = 1.0
        for link in path_links(path):
            cp.link_use[k, pairs[link]] = 1.0
    return cp
