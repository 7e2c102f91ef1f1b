"""One boat's logic without a bus (pure, time passed in): :mod:`common.boat.node` (the boat node),
:mod:`common.boat.modes` (hold, anchor, evade steering), :mod:`common.boat.state` (the records it resumes from).
The wiring is :mod:`services.boat`.
"""
