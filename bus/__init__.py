"""The wire every process of the stack shares.

- ``bus.keys``: every Zenoh key expression (``<namespace>/<entity>/<id>/<stream>``).
- ``bus.schema``: the wire API in one import (a facade): the typed messages of
  ``bus.messages`` and the versioned binary format of ``bus.codec`` (``encode``, ``decode``).
- ``bus.commands``, ``bus.reports``, ``bus.robots``, ``bus.setup``, ``bus.frames``: command layouts,
  the typed reports messages carry, robot ids and state names, the sim set-up, frame helpers.
- ``bus.validation``: the stack side's input checks, one message style.
- ``bus.stackfile``, ``bus.security``, ``bus.runtime``: stack files (the graph), per-run
  credentials and access control, the node runtime every process uses.
- ``bus.session``: Zenoh session configuration (router-less loopback peers by default).
- ``bus.node``: ``Bus``, typed publish/subscribe that logs and drops malformed messages.
- ``bus.recording``: MCAP recording, crash-tolerant read-back, and replay on the bus.
- ``bus.mcap_schemas``, ``bus.aria``, ``bus.properties``, ``bus.models``: the recordings'
  JSON schemas, the Pioneer's ARIA packet codec, the robots' URDF properties and files.

Submodules are not imported here, so ``import bus.keys`` does not load Zenoh.
"""
