"""`python -m cpsnav.cli`: the `cpsnav` command."""

import sys

from cpsnav.cli import main

sys.exit(main())
