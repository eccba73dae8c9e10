"""``python -m nbo_casadi.reproduction``: the reproduction's command line (``nbo-reproduce``)."""

import sys

from .cli import main

sys.exit(main())
