"""``python -m winglap.studies.wedge.animation RESULTS OUT_DIR``."""
from winglap.studies.wedge.animation.render import main

raise SystemExit(main())
