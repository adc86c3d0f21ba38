"""``python -m esn_fmu`` is the ``esn-fmu`` command."""

import sys

from .cli import main

sys.exit(main())
