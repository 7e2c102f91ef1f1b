"""Numeric bounds shared by the file schemas (:mod:`common.scenario`) and the command line (:mod:`services.args`).

Standard library only, like :mod:`common.errors` and :mod:`common.keys`: the CLI's argument types import nothing
else, so ``sailfleet acl`` runs on a host with a checkout and no dependencies (deploy/zenoh/acl/make_acl.py).
"""

from __future__ import annotations

from typing import Final

__all__ = ["SEED_MAX"]

#: The largest random seed (a scenario's ``seed``, the ``--seed`` options). numpy's generators take any integer
#: >= 0; this bound keeps a seed an int64, as a recording or a JSON reader stores it.
SEED_MAX: Final = 2**63 - 1
