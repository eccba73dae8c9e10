"""The PDA information reduction factor q2 from its definition, and the fit the plan books.

    python tools/fit_pda_q2.py [--samples 100000] [--gate-probability 0.99]

The probabilistic data association filter's expected posterior covariance obeys the modified
Riccati equation (Fortmann, Bar-Shalom, Scheffe, Gelfand, "Detection thresholds for
tracking in clutter", IEEE Trans. Automatic Control 30(3), 1985)

    E[P+] = P - q2 K S K^T,   0 <= q2 <= Pd P_G,

with q2 depending on Pd, the gate probability P_G and n, the expected number of false
alarms in the gate. In whitened innovations (S = I, gate |nu|^2 < gamma, area pi gamma) the
PDAF posterior is P - K [(1 - beta_0) I - (sum_i beta_i nu_i nu_i^T - nu nu^T)] K^T with
the parametric (Poisson) weights

    beta_i = L_i / (1 - Pd P_G + sum_j L_j),   beta_0 = (1 - Pd P_G) / (1 - Pd P_G + sum_j L_j),
    L_i = Pd N(nu_i; 0, I) / lambda_w,   nu = sum_i beta_i nu_i,

lambda_w = n / (pi gamma) the whitened clutter density, so by isotropy

    q2 = E[(1 - beta_0) - 1/2 tr(sum_i beta_i nu_i nu_i^T - nu nu^T)]

over the target's detection (Pd, truncated to the gate) and the Poisson clutter uniform in
the gate (:func:`q2_monte_carlo`). The plan books the closed form of Kershaw and Evans
("Optimal waveform selection for tracking systems", IEEE Trans. Information Theory 40(5),
1994), q2 ~ Pd P_G / (1 + a n Pd^-b), its constants (a, b) least-squares fitted here to the
Monte Carlo over Pd in [0.2, 1], n in [0.02, 5] (:data:`nbo_casadi.sensor.PDA_Q2_FIT`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

PDS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.0)
CLUTTER_IN_GATE = (0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0)


def q2_monte_carlo(
    pd: float, gate_probability: float, n: float, samples: int, seed: int = 0, kmax: int = 40
) -> float:
    """q2 of the module docstring by ``samples`` draws (clutter counts capped at ``kmax``)."""
    rng = np.random.default_rng(seed)
    gamma = -2.0 * np.log1p(-gate_probability)
    lam = n / (np.pi * gamma)
    count = np.minimum(rng.poisson(n, samples), kmax)
    rr, th = gamma * rng.random((samples, kmax)), 2 * np.pi * rng.random((samples, kmax))
    z = np.stack([np.sqrt(rr) * np.cos(th), np.sqrt(rr) * np.sin(th)], -1)
    present = np.arange(kmax)[None] < count[:, None]
    v = rng.normal(size=(samples, 2))
    detected = (rng.random(samples) < pd) & (np.sum(v * v, 1) < gamma)
    z = np.concatenate([z, v[:, None]], 1)
    present = np.concatenate([present, detected[:, None]], 1)
    L = np.where(present, pd * np.exp(-0.5 * np.sum(z * z, -1)) / (2 * np.pi) / lam, 0.0)
    den = 1.0 - pd * gate_probability + L.sum(1)
    beta, beta0 = L / den[:, None], (1.0 - pd * gate_probability) / den
    nu = np.einsum("si,sij->sj", beta, z)
    spread = np.einsum("si,si->s", beta, np.sum(z * z, -1)) - np.sum(nu * nu, 1)
    return float(np.mean((1.0 - beta0) - 0.5 * spread))


def fit(samples: int, gate_probability: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b), the grid of Monte Carlo q2 (Pd x n) and the fit's q2 on it."""
    from scipy.optimize import least_squares

    grid = np.array(
        [
            [q2_monte_carlo(pd, gate_probability, n, samples, seed=100 * i + j) for j, n in
             enumerate(CLUTTER_IN_GATE)]
            for i, pd in enumerate(PDS)
        ]
    )  # fmt: skip
    P, N = np.meshgrid(PDS, CLUTTER_IN_GATE, indexing="ij")
    ratio = grid / (P * gate_probability)

    def model(th):
        return 1.0 / (1.0 + th[0] * N * P ** (-th[1]))

    res = least_squares(lambda th: (model(th) - ratio).ravel(), [0.4, 1.5])
    return res.x, grid, P * gate_probability * model(res.x)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--gate-probability", type=float, default=0.99)
    args = ap.parse_args(argv)
    (a, b), grid, fitted = fit(args.samples, args.gate_probability)
    print(f"a = {a:.4f}, b = {b:.4f}")
    print(f"largest |q2 fit - q2 Monte Carlo| = {np.max(np.abs(fitted - grid)):.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
