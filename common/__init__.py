"""sailfleet's pure domain code: no I/O, no clocks; time is always an argument.

No mutable global state, except two bounded memos of pure results, so that a call returns the same values with
or without them: :mod:`common.geodesy` caches the unit vectors of the lines it measured (cleared when full), and
:mod:`common.boat.modes` the anchor line's controller parameters (an ``lru_cache`` of 64).

Frames and units inside this package follow the paper (Jaulin & Le Bars): local flat positions in metres
(x East, y North), angles in radians from East counter-clockwise, psi the direction the wind blows toward.
Conversions to and from the wire conventions are defined in :mod:`common.frames`.
"""
