"""The target block of one-UAV plans (docs/model.md, 9, 9b and 10).

In the shared-plan NLP (``planner.coordination: shared``), and in a greedy plan of many
targets, one target's belief recursion, its stage traces and its cost-to-go, is a CasADi
function of the agent's own path and the target's parameters, mapped over the M targets
(:func:`nbo_casadi.nbo.build_problem` builds it). Two things are built on that block here:

- :func:`split_derivatives`: the gradient and Lagrangian Hessian IPOPT is given, split at
  the block, so that its derivatives are one function mapped over the targets;
- :func:`message_scoring`: the belief as a function of the booked messages' arguments,
  with the prefix and suffixes of the recursion, which the comm search
  (:class:`nbo_casadi.search.SequenceScorer`) scores candidate sequences with.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class TargetBlock:
    """One target's belief recursion as a one-UAV plan maps it over the targets:
    the block's input symbols, its own path among them (2 x H, the planned UAV's positions
    at nodes 1..H), its cost (sum_k Tr P+_k + ECTG) in those symbols, and the NLP's
    arguments of the mapped call, in (x, p)."""

    inputs: list
    own: ca.SX
    cost: ca.SX
    args: list
    n_targets: int
    mapped: ca.Function  # the block mapped over the targets, as the NLP calls it
    messages: tuple[int, int]  # where the booked messages' sender positions and lag weights are
    # (inputs) -> the covariance after stages 0..H-2 (10 x (H - 1), upper triangles); and
    # for k = 1..H-1, (inputs, P_start (10)) -> the cost from stage k on, from P_start
    prefix: ca.Function
    suffixes: tuple[ca.Function, ...]


@dataclass(frozen=True)
class MessageScoring:
    """The shared-plan frame's belief cost as a function of the booked messages' arguments
    m = [vec(sel); vec(w)] (each step's sender position, each step's weight per lag) in
    place of the values the comm parameters give them (:func:`message_scoring`): what the
    comm search scores candidate sequences with on a fixed trajectory."""

    # (x, p, m) -> B = sum_k sum_m Tr P+_{m,k+1} + sum_m ECTG_m (J's belief, in J's order)
    belief: ca.Function
    # (x, p) -> dm / d comm_w: m is linear in the comm weights (sel_k = sum_{g, lag}
    # w_k[g, lag] pos(g, k - lag)), so m(x, p) = (dm / d comm_w) comm_w
    jacobian: ca.Function
    # (x, p, m) -> every target's covariance after stages 0..H-2 (10 x (H - 1) M, upper
    # triangles, target-major)
    prefix: ca.Function
    # for k = 1..H-1: (x, p, P_k (10 x M), m) -> S_k = sum_m (cost of target m from stage k
    # on, from P_k), so that B(m) = B(a) - S_k(a) + S_k(m) when m and a differ from step k
    suffixes: tuple[ca.Function, ...]
    steps: np.ndarray  # the plan step of each entry of m

    @property
    def functions(self) -> tuple[ca.Function, ...]:
        """The functions the search evaluates (compiled together)."""
        return (self.belief, self.prefix, *self.suffixes)


def message_scoring(x: ca.SX, p: ca.SX, comm_w: ca.SX, block: TargetBlock) -> MessageScoring:
    """:class:`MessageScoring` of a shared-plan NLP's mapped target ``block``."""
    sel, w = (block.args[i] for i in block.messages)
    m = ca.SX.sym("m", sel.numel() + w.numel())
    args = list(block.args)
    args[block.messages[0]] = ca.reshape(m[: sel.numel()], sel.shape)
    args[block.messages[1]] = ca.reshape(m[sel.numel() :], w.shape)
    trace, ectg = block.mapped(*args)
    M = block.n_targets
    calls = {"never_inline": True}
    prefix = block.prefix.map("nbo_target_prefix_map", "serial", M, [], [], calls)
    suffixes = []
    for k, fn in enumerate(block.suffixes, start=1):
        start = ca.SX.sym("P_start", 10, M)
        mapped = fn.map(f"nbo_target_suffix_{k}_map", "serial", M, [], [], calls)
        suffixes.append(
            ca.Function(
                f"nbo_message_suffix_{k}", [x, p, start, m], [ca.sum2(mapped(*args, start))]
            )
        )
    n_sel = sel.shape[1]
    return MessageScoring(
        ca.Function(
            "nbo_message_belief",
            [x, p, m],
            [ca.sum2(ca.sum1(trace.T)) + ca.sum1(ectg.T)],
            ["x", "p", "m"],
            ["belief"],
        ),
        ca.Function(
            "nbo_message_jacobian",
            [x, p],
            [ca.densify(ca.jacobian(ca.vertcat(ca.vec(sel), ca.vec(w)), ca.vec(comm_w)))],
        ),
        ca.Function("nbo_message_prefix", [x, p, m], [prefix(*args)]),
        tuple(suffixes),
        np.concatenate(
            [np.repeat(np.arange(n_sel), 2), np.repeat(np.arange(w.shape[1]), w.shape[0])]
        ),
    )


def split_derivatives(nlp: dict, f_rest: ca.SX, block: TargetBlock) -> dict:
    """IPOPT's gradient and Hessian of the Lagrangian of an NLP with a mapped target block,
    split at the block, as ``nlpsol`` options (``grad_f``, ``hess_lag``); {} where the split
    does not apply.

    With f = sum_m c_m(o(x), p) + f_rest(x, p), where the block's inputs that depend on x,
    o, are a selection o = S x of the NLP's variables (the planned states of multiple
    shooting: the agent's own path, and in a joint plan the other UAVs' end positions and
    the lifted message-sender positions):

        grad f     = S^T sum_m grad_o c_m + grad f_rest
        hess L     = lam_f S^T (sum_m hess_o c_m) S + hess (lam_f f_rest + lam_g^T g)

    The block's gradient and Hessian in o are one function mapped over the targets (a loop
    in the generated code), where CasADi's own derivatives of the SX graph call the block's
    derivative once per target and planned coordinate, each call copying every input
    (docs/performance.md has the sizes)."""
    x, p, g = nlp["x"], nlp["p"], nlp["g"]
    own_at = next(i for i, v in enumerate(block.inputs) if v is block.own)
    planned = [own_at] + [
        i for i, a in enumerate(block.args) if i != own_at and a.numel() and ca.depends_on(a, x)
    ]
    S = ca.jacobian(ca.vertcat(*[ca.vec(block.args[i]) for i in planned]), x)
    if ca.depends_on(S, x) or ca.depends_on(S, p):
        return {}
    S = ca.evalf(S)
    o = ca.vertcat(*[ca.vec(block.inputs[i]) for i in planned])
    hess_c, grad_c = ca.hessian(block.cost, o)
    # empty inputs (no history, no delay) left out: mapped, CasADi's C copies them from null
    used = [n for n, v in enumerate(block.inputs) if v.numel()]
    derivatives = ca.Function(
        "nbo_target_derivatives",
        [block.inputs[n] for n in used],
        [block.cost, grad_c, ca.vec(hess_c)],
    ).map("nbo_target_derivatives_map", "serial", block.n_targets, [], [])
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
    rest_grad = ca.Function("nbo_rest_grad", [x, p], [f_rest, ca.gradient(f_rest, x)])
    rest_hess = ca.Function(
        "nbo_rest_hess",
        [x, p, lam_f, lam_g],
        [ca.triu(ca.hessian(lam_f * f_rest + ca.dot(lam_g, g), x)[0])],
    )
    xm, pm = ca.MX.sym("x", x.numel()), ca.MX.sym("p", p.numel())
    lfm, lgm = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    args = ca.Function("nbo_target_inputs", [x, p], [block.args[n] for n in used])(xm, pm)
    cost, grad, hess = derivatives(*args)
    n = o.numel()
    f_r, grad_r = rest_grad(xm, pm)
    hess_r = rest_hess(xm, pm, lfm, lgm)
    f = ca.sum2(cost) + f_r
    grad_f = grad_r + ca.mtimes(S.T, ca.sum2(grad))
    hess_l = hess_r + ca.triu(lfm * ca.mtimes([S.T, ca.reshape(ca.sum2(hess), n, n), S]))
    return {
        "grad_f": ca.Function("nlp_grad_f", [xm, pm], [f, grad_f], ["x", "p"], ["f", "grad_f_x"]),
        "hess_lag": ca.Function(
            "nlp_hess_l",
            [xm, pm, lfm, lgm],
            [hess_l],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        ),
    }
