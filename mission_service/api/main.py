"""The app factory: ``create_app(settings)`` builds the FastAPI app of the service.

The lifespan makes the :class:`~mission_service.service.MissionService` (storage, worker
pool, MAVLink fleet) and puts it on ``app.state.service``; routes reach it through
:data:`~mission_service.api.deps.ServiceDep`. To extend the service, pass more routers
(``routers=(*ROUTERS, runs.router)``) and lifespans: async context managers entered
with the app once the service runs, e.g. a closed loop that calls
``app.state.service.maps.apply_observations(...)`` and ``plan_from(...)``.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable, Sequence
from contextlib import AbstractAsyncContextManager, AsyncExitStack, asynccontextmanager

from fastapi import APIRouter, FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute

from mission_service import __version__
from mission_service.api import errors
from mission_service.api.routes import ROUTERS
from mission_service.api.security import GuardMiddleware, document_guard
from mission_service.core.config import Settings
from mission_service.service import MissionService

Lifespan = Callable[[FastAPI], AbstractAsyncContextManager[None]]

DESCRIPTION = """Mission planning for drone swarms searching a wildfire: scenarios, their uncertainty
maps and smoke forecasts, expected information distributions, multi-agent ergodic plans as jobs,
MAVLink missions and vehicles. Units: metres, seconds, degrees. Grids are `shape` [ny, nx] and a flat
row-major `values` list indexed [y, x] (row 0 is the south edge). Requests that change state need
`Authorization: Bearer <token>`. Errors are RFC 9457 problem details (`application/problem+json`: type,
title, status, detail; a 422 lists the fields at fault in `errors`). Lists page alike: `?offset=&limit=`,
answered as `data`, `count` (the whole list's), `offset` and `limit`."""


def operation_id(route: APIRoute) -> str:
    """A route's OpenAPI operation id: its function's name in camelCase, ``read_`` spelt ``get``
    (``read_scenario`` -> ``getScenario``), so that generated clients read well."""
    verb, *rest = route.name.split("_")
    return ("get" if verb == "read" else verb) + "".join(word.capitalize() for word in rest)


def create_app(
    settings: Settings | None = None, *, routers: Sequence[APIRouter] = ROUTERS, lifespans: Sequence[Lifespan] = ()
) -> FastAPI:
    """The service's app for ``settings`` (default: read from the environment).

    Refuses settings with auth on and no token: ``serve`` generates one first.
    """
    settings = settings or Settings()
    if settings.auth and settings.token is None:
        raise ValueError("auth is on but no token is set (MISSION_SERVICE_TOKEN); `serve` generates one")

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        service = MissionService(settings)
        app.state.service = service
        await asyncio.to_thread(service.start, asyncio.get_running_loop())
        try:
            async with AsyncExitStack() as stack:
                for extension in lifespans:
                    await stack.enter_async_context(extension(app))
                yield
        finally:
            await asyncio.to_thread(service.close)

    app = FastAPI(
        title="Wildfire ergodic search mission service",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        generate_unique_id_function=operation_id,
    )
    app.state.settings = settings
    errors.install(app)
    for router in routers:
        app.include_router(router)
    token = settings.token.get_secret_value() if settings.auth and settings.token is not None else None
    app.add_middleware(
        GuardMiddleware, token=token, protect_reads=settings.protect_reads, max_body_bytes=settings.max_body_bytes
    )

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            schema = document_guard(schema, auth=token is not None, protect_reads=settings.protect_reads)
            app.openapi_schema = errors.document_problems(schema)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
