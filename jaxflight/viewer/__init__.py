"""Browser flight and replay: ``jaxflight fly`` and ``jaxflight view`` (needs the ``viewer`` extra, aiohttp).

- ``flight``: ``FlightSimulator`` (the real-time single-aircraft step, reset to trim) and
  ``parse_message`` (what the page may send).
- ``geometry``: ``aircraft_geometry`` (the aircraft's elements as panels for the page).
- ``replay``: ``replay_data`` (a recording as the replay page reads it).
- ``server``: the aiohttp application (imports aiohttp; the other modules do not).
- ``static/``: the page, with three.js vendored from npm (``static/three/``, MIT licence).

``import jaxflight`` imports none of this.
"""
