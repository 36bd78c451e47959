"""``python -m winglap.studies.season``."""
import sys

from winglap.studies.season.study import main

sys.exit(main())
