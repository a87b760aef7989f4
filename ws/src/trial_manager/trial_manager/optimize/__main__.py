"""``python -m trial_manager.optimize optimize|report ...`` (the same sub-commands as ``flock``)."""

import sys

from .cli import main

sys.exit(main())
