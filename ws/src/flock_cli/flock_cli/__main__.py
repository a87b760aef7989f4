"""``python -m flock_cli``: the ``flock`` command line (what the ``flock`` script runs)."""
import sys

from flock_cli.cli import main

sys.exit(main())
