"""``python -m sitl_bridge`` runs the ``swarmsearch`` command line."""

import sys

from sitl_bridge.cli import main

sys.exit(main())
