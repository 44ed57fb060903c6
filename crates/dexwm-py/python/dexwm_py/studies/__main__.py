"""`python -m dexwm_py.studies`."""

import sys

from dexwm_py.studies import main

sys.exit(main())
