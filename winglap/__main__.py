"""``python -m winglap``: the command line."""
import sys

from winglap._main import main

sys.exit(main())
