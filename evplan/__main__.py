"""``python -m evplan``: same as the ``evplan`` command."""

import sys

from evplan.cli import main

sys.exit(main())
