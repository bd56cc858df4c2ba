"""``python -m camarray.cli``: the same as the ``camarray`` command."""

import sys

from camarray.cli import main

sys.exit(main())
