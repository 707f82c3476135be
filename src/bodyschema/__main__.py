"""``python -m bodyschema``: the same as the ``bodyschema`` command."""

import sys

from bodyschema.cli import main

sys.exit(main())
