"""``python -m services.signalk``: see :mod:`services.signalk`."""

import sys

from services.signalk import main

sys.exit(main())
