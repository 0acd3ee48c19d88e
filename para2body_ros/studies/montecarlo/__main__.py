"""``python -m para2body_ros.studies.montecarlo``: the ``montecarlo`` command."""

import sys

from .cli import main

sys.exit(main())
