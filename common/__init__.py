"""sailfleet's pure domain code: no I/O, no clocks; time is always an argument.

No mutable global state, except one bounded memo of pure results: :mod:`common.geodesy` caches the unit
vectors of the lines it measured (cleared when full), so a call returns the same floats with or without it.

Frames and units inside this package follow the paper (Jaulin & Le Bars): local flat positions in metres
(x East, y North), angles in radians from East counter-clockwise, psi the direction the wind blows toward.
Conversions to and from the wire conventions are defined in :mod:`common.frames`.
"""
