"""The flight log: MCAP files with JSON records and Foxglove's messages, served live too.

``records`` is the schema of what the app logs each tick (``/control``, ``/obstacles``,
``/cloud``), ``log`` the writer thread and the reader, ``foxglove_scene`` the 3-D scene
messages, ``foxglove_live`` the WebSocket server, ``ulog`` reads PX4's own ULog.
"""
