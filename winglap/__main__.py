"""``python -m winglap``: the command line."""
import sys

from winglap.cli import main

sys.exit(main())
