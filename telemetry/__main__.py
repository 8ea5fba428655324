"""``python -m telemetry``: the same as the ``telemetry`` command."""

import sys

from telemetry.cli import main

sys.exit(main())
