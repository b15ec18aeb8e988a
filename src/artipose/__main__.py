"""``python -m artipose``: the same as the ``artipose`` command."""

import sys

from .cli import main

sys.exit(main())
