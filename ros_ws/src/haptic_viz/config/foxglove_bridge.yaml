# foxglove_bridge parameters (haptic_viz/foxglove_bridge.py DEFAULTS; a test keeps them equal).
# Foxglove: Open connection -> Foxglove WebSocket -> ws://<host>:<port> (logged at start).
foxglove_bridge:
  ros__parameters:
    host: 127.0.0.1         # localhost only (no authentication); 0.0.0.0: every interface
    port: 8765              # 0: any free port (the node logs the URL)
    topics: []              # exact topic names to bridge; empty: every topic of the graph
    exclude: []             # regexes, each matched against the whole topic name, never bridged
    discovery_period: 1.0   # [s] between looks for new topics
