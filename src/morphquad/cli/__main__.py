"""``python -m morphquad.cli``: the ``morphquad`` command."""

import sys

from . import main

sys.exit(main())
