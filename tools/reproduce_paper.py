#!/usr/bin/env python
"""Regenerate every study of the paper's section 6 into one folder: ``nbo-reproduce`` run
from a checkout (the same flags, the same files). See :mod:`nbo_casadi.reproduction.cli`.

    python tools/reproduce_paper.py --out out/paper --figures docs/figures   # full size
    python tools/reproduce_paper.py --out out/quick --runs-scale 0.04 --steps 10 --horizon 4
    python tools/reproduce_paper.py --out out/paper --only tradeoff,sensitivity
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nbo_casadi.reproduction.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
