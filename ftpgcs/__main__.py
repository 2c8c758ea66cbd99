"""`python -m ftpgcs` runs the command line."""

import sys

from ftpgcs.cli import main

sys.exit(main())
