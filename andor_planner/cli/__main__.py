"""``python -m andor_planner.cli``: the `andor` command."""
import sys

from . import main

sys.exit(main())
