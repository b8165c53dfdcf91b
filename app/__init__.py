"""sglafollow application layer: frame sources, command line, (later) MAVLink link and real-time loop.

Dependency direction: ``app`` uses ``tracker`` and ``control``; never the other way round.
"""
