"""Run the command line as ``python -m workbench``."""

import sys

from workbench.cli import main

sys.exit(main())
