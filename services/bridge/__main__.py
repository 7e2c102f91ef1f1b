"""``python -m services.bridge``: see :mod:`services.bridge`."""

import sys

from services.bridge import main

sys.exit(main())
