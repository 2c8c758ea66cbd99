"""The live web map of the fleet: a read-only page in the browser, served by ftpgcs itself.

scene.py (the plan in WGS84), live.py (the state a page is sent: a snapshot, then deltas),
server.py (HTTP + Server-Sent Events, standard library), serve.py (the --web options of a
command), replay.py (a log directory replayed); static/ holds the page and Leaflet (BSD-2).
The monitor feeds it through telemetry/web_feed.py.
"""
