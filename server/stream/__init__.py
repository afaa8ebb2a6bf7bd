"""The WebSocket stream, one concern a module (the route, server/routes/stream.py, only runs a session):

- ``controls``: the controls value (scene, camera, lights, objects, request fields, ...) and the one
  table of controls it is driven by; ``apply(message, defaults)`` gives the next value.
- ``motion``: the camera, light and object motion controls as pure functions.
- ``session``: one client's frame scheduling (latest wins, preview, idle refine, accumulation).
- ``accumulation``: how far a still view has accumulated (both paths count their samples there).
- ``reference``: the progressive path-traced frames of a path-traced method, the reference control's job.
- ``protocol``: the wire format (frame header, JSON messages) and the parsing of a control message.

Nothing here imports the package ``server`` itself or its routes (no import loop through the app).
"""
