"""Watching a swarm: the browser view (server, live, replay, model, recording, web/) and the
Foxglove server (foxglove, foxglove_feed), live or from a recording."""
