"""``python -m winglap.studies.shooting``."""
from winglap.studies.shooting.study import main

main()
