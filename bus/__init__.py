"""The wire every process of the stack shares.

- ``bus.keys``: every Zenoh key expression (``<namespace>/<entity>/<id>/<stream>``).
- ``bus.schema``: the versioned binary message format and the typed messages.
- ``bus.session``: Zenoh session configuration (router-less loopback peers by default).
- ``bus.node``: ``Bus``, typed publish/subscribe that logs and drops malformed messages.
- ``bus.recording``: MCAP recording, crash-tolerant read-back, and replay on the bus.

Submodules are not imported here, so ``import bus.keys`` does not load Zenoh.
"""
