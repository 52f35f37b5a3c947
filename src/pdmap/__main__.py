"""``python -m pdmap``: the ``pdmap`` command (:mod:`pdmap.cli`)."""

import sys

from pdmap.cli import main

sys.exit(main())
