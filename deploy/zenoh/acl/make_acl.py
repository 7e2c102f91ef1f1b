"""``python deploy/zenoh/acl/make_acl.py ...`` is ``sailfleet acl ...`` (the generator lives in services/acl).

Kept so that a host with a checkout but no installed ``sailfleet`` can still write a bundle: the generator uses
the standard library only.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from services.acl import main

sys.exit(main())
