"""``python -m backend.cli`` is ``erlab``."""

import sys

from backend.cli import main

sys.exit(main())
