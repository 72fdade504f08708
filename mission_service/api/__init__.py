"""The HTTP API: the app factory (:mod:`.main`), dependencies, and one router per resource."""
