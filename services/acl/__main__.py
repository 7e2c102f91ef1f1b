"""``python -m services.acl``: see :mod:`services.acl`."""

import sys

from services.acl import main

sys.exit(main())
