"""The operator dashboard: a page at ``/`` that follows a run live (see README, Dashboard).

The page is plain HTML, CSS and JavaScript modules in ``static/``, shipped as package
data and served by :data:`router`; it fetches nothing from outside the service.
"""

from mission_service.dashboard.routes import router

__all__ = ["router"]
