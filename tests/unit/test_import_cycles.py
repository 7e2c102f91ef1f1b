"""No package and one of its own modules import each other.

import-linter's acyclic contract (pyproject.toml, ``make layers``) looks for cycles between siblings only, so a
package whose ``__init__`` imports a submodule that imports the package back (``services.demo`` and
``services.demo.app`` once shared constants that way) passes it; this test closes that gap with grimp, the graph
library import-linter is built on.
"""

from __future__ import annotations

import grimp


def test_no_package_and_its_submodule_import_each_other() -> None:
    graph = grimp.build_graph("common", "services", cache_dir=None)
    cycles = [
        f"{package} <-> {module}"
        for package in sorted(graph.modules)
        for module in sorted(graph.find_descendants(package))
        if graph.direct_import_exists(importer=module, imported=package)
        and graph.chain_exists(importer=package, imported=module)
    ]
    assert not cycles, f"a module imports its own package, which imports it: {cycles} (move the shared names down)"
