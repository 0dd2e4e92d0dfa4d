"""A local web view of a run: map, wall, Gantt, vehicles and events, live or replayed.

state.py folds what the run knows into one JSON-able state (pure); server.py serves the
page (static/) and the state over HTTP with server-sent events; live.py feeds it from a
running executive; replay.py from a finished run's directory.  See docs/view.md.
"""
