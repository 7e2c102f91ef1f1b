"""The voyage recording, shared by the services that write and read it: :mod:`services.recording.recorder`
(the SQLite recorder the monitor writes, replay and plot read) and :mod:`services.recording.export` (GPX and
GeoJSON tracks, for ``sailfleet monitor --export`` and ``sailfleet plot``).
"""
