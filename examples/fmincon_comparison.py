"""Against the paper's fmincon formulation, in the comparison's cheapest mode
===========================================================================

From a checkout::

    python examples/fmincon_comparison.py [--out out/examples/fmincon]

``tools/fmincon_compare.py`` solves snapshots of a simulated run with IPOPT on this
package's multiple-shooting NLP and with :mod:`nbo_casadi.reference`, an independent
implementation of the paper's formulation (single shooting, finite-difference gradients,
SciPy's SLSQP as fmincon's ``sqp``; no CasADi), and, where GNU Octave and its optim package
are installed, with Octave's ``fmincon`` too. Both optima are scored with the reference
objective. Here it runs in its cheapest mode: one simulated step (a snapshot per agent) and
one comm sequence per snapshot::

    python tools/fmincon_compare.py scenarios/two_uav.yaml --steps 1 --sequences 1

Without Octave the fmincon columns are left out and the rest runs as usual.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))  # the comparison is a tool of the checkout

import fmincon_compare  # noqa: E402

ap = argparse.ArgumentParser(description="the fmincon comparison, cheapest mode")
ap.add_argument("--out", type=Path, default=Path("out/examples/fmincon"))
args = ap.parse_args()
args.out.mkdir(parents=True, exist_ok=True)

# %%
# Is fmincon there?
# -----------------
# The comparison calls Octave only when ``octave`` is on the PATH and its optim package
# provides ``fmincon``; the rest of the table needs neither.

if fmincon_compare.octave_available():
    print("GNU Octave with optim: fmincon is compared as well")
else:
    print("no GNU Octave with optim here: IPOPT against SLSQP only. To add fmincon (Debian,")
    print("Ubuntu), install both and run the same command, or its tests:")
    print("  sudo apt-get install --no-install-recommends octave octave-optim")
    print("  python tools/fmincon_compare.py scenarios/two_uav.yaml --steps 1 --sequences 1")
    print("  python -m pytest tests/test_fmincon.py -k octave")

# %%
# The comparison
# --------------
# Per row: the objectives at IPOPT's and SLSQP's optimum (``J``), their relative
# difference, the largest control difference, iterations, solve times and their ratio;
# then the summary. ``--json`` keeps the rows.

scene = ROOT / "scenarios" / "two_uav.yaml"
cheapest = ["--steps", "1", "--sequences", "1", "--json", str(args.out / "fmincon_compare.json")]
if fmincon_compare.main([str(scene), *cheapest]) != 0:
    raise RuntimeError("tools/fmincon_compare.py failed (its message is above)")
