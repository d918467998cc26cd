"""``python -m zrob_imrl`` is the ``zrob`` command."""

import sys

from .cli import main

sys.exit(main())
