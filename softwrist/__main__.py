"""`python -m softwrist` is the `softwrist` command."""

import sys

from .cli import main

sys.exit(main())
