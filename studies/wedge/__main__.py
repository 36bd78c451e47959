"""``python -m winglap.studies.wedge``."""
import sys

from winglap.studies.wedge.study import main

sys.exit(main())
