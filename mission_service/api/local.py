"""The service in this process, on a free port of 127.0.0.1, and a small client for it.

:class:`LocalService` runs the app (``create_app``: the whole API, runs included) under
uvicorn in a thread, with a fresh random token, its worker pool and its data directory;
:meth:`LocalService.stop` shuts it down as ``serve`` does on SIGTERM (runs suspended,
their swarms and the workers stopped by pid). :class:`Client` speaks JSON and reads
server-sent events with the standard library only, so the demo needs nothing the
service does not.

Example
-------
::

    with LocalService(Path("data")) as service:
        client = service.client()
        scenario = client.post("/scenarios/generate", {"seed": 0})
"""

from __future__ import annotations

import json
import secrets
import socket
import ssl
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import uvicorn
from pydantic import SecretStr

from mission_service.api.main import create_app
from mission_service.core.config import Settings


class ServiceError(RuntimeError):
    """The service answered with an error status: ``status``, ``detail`` and the whole ``problem``
    (its RFC 9457 problem details; for a 422, ``problem["errors"]`` lists the fields at fault)."""

    def __init__(self, status: int, detail: str, problem: dict[str, Any] | None = None) -> None:
        super().__init__(f"HTTP {status}: {detail}")
        self.status, self.detail, self.problem = status, detail, problem or {}


class Client:
    """JSON over HTTP(S) to ``base_url`` with the bearer ``token`` (``context``: TLS verification)."""

    def __init__(
        self, base_url: str, token: str, *, timeout_s: float = 60.0, context: ssl.SSLContext | None = None
    ) -> None:
        self.base_url = base_url
        self.context = context
        self._headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
        self.timeout_s = timeout_s

    def _open(self, method: str, path: str, body: Any = None, timeout_s: float | None = None):
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(self.base_url + path, data=data, method=method, headers=self._headers)
        try:
            return urllib.request.urlopen(request, timeout=timeout_s or self.timeout_s, context=self.context)
        except urllib.error.HTTPError as exc:
            try:
                problem = json.loads(exc.read())
            except ValueError:
                problem = None
            if not isinstance(problem, dict):
                raise ServiceError(exc.code, str(exc.reason)) from None
            raise ServiceError(exc.code, str(problem.get("detail", exc.reason)), problem) from None

    def get(self, path: str) -> Any:
        with self._open("GET", path) as response:
            return json.loads(response.read())

    def post(self, path: str, body: Any = None) -> Any:
        with self._open("POST", path, body if body is not None else {}) as response:
            return json.loads(response.read())

    def events(self, path: str, timeout_s: float = 600.0) -> Iterator[tuple[str, dict]]:
        """(event, data) of a server-sent event stream until the server ends it."""
        name = "message"
        with self._open("GET", path, timeout_s=timeout_s) as response:
            for raw in response:
                line = raw.decode().rstrip("\r\n")
                if line.startswith("event: "):
                    name = line.removeprefix("event: ")
                elif line.startswith("data: "):
                    yield name, json.loads(line.removeprefix("data: "))


class LocalService:
    """The service under uvicorn in a thread of this process; see the module docstring.

    Parameters
    ----------
    data_dir : folder of its SQLite database.
    workers : worker processes for plans and smoke simulations.
    """

    def __init__(self, data_dir: Path, *, workers: int = 2) -> None:
        self.token = secrets.token_urlsafe(24)
        self.settings = Settings(data_dir=data_dir, token=SecretStr(self.token), workers=workers, log_level="warning")
        self.url = ""
        self._server: uvicorn.Server | None = None
        self._thread: threading.Thread | None = None

    def start(self, timeout_s: float = 90.0) -> LocalService:
        """Bind a free port of 127.0.0.1, start serving, wait until /readyz answers 200."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{sock.getsockname()[1]}"
        config = uvicorn.Config(create_app(self.settings), log_level="warning", lifespan="on")
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(
            target=self._server.run, kwargs={"sockets": [sock]}, name="service", daemon=True
        )
        self._thread.start()
        client, deadline = self.client(), time.monotonic() + timeout_s
        while True:
            try:
                if client.get("/readyz")["status"] == "ready":
                    return self
            except (ServiceError, OSError):
                pass
            if not self._thread.is_alive() or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError("the service did not get ready")
            time.sleep(0.1)

    def client(self) -> Client:
        return Client(self.url, self.token)

    def stop(self, timeout_s: float = 60.0) -> None:
        """Shut down as on SIGTERM: active runs suspended, swarms and workers stopped. Idempotent."""
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout_s)

    def __enter__(self) -> LocalService:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
