"""Bearer token and limits: 401 and nothing changed without the token, reads open or
protected by a setting, a generated token printed once, auth off only when asked, 413."""

from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import uuid

import httpx
import numpy as np
import pytest
from service_helpers import Server, wait_plan

from mission_service.api.main import create_app
from mission_service.core.config import Settings


def _state(api, scenario_id: str) -> dict:
    """What a refused request must leave as it was."""
    return {
        "scenarios": api.get("/scenarios", params={"limit": 1000}).json(),
        "map": api.get(f"/scenarios/{scenario_id}/map").json(),
        "forecast": api.get(f"/scenarios/{scenario_id}/forecast").status_code,
        "plans": api.get("/plans", params={"limit": 1000}).json()["count"],
        "vehicles": api.get("/vehicles").json()["count"],
    }


def _npy() -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.zeros((100, 100)))
    return buffer.getvalue()


@pytest.mark.parametrize(
    "headers", [{}, {"Authorization": "Bearer wrong-token-0123456789"}, {"Authorization": "Basic dXNlcjpwYXNz"}]
)
def test_changes_without_the_token_are_401_and_change_nothing(api, anon, scenario, plan, headers):
    sid, pid = scenario["id"], plan["id"]
    before = _state(api, sid)
    requests = [
        ("POST", "/scenarios", {"json": {"extent": [10, 10], "shape": [8, 8], "starts": [[1, 1]]}}),
        ("POST", "/scenarios/generate", {"json": {"seed": 1}}),
        ("POST", "/scenarios", {"content": b"{not json", "headers": {"content-type": "application/json"}}),
        ("DELETE", f"/scenarios/{sid}", {}),
        ("PUT", f"/scenarios/{sid}/map", {"json": {"shape": [100, 100], "values": [0.0] * 10_000}}),
        ("PUT", f"/scenarios/{sid}/map/file", {"files": {"file": ("v.npy", _npy())}}),
        ("POST", f"/scenarios/{sid}/map/observations", {"json": {"observations": [{"x": 1, "y": 1, "visibility": 1}]}}),
        ("PUT", f"/scenarios/{sid}/forecast", {"files": {"file": ("f.npz", b"")}}),
        ("POST", f"/scenarios/{sid}/forecast/simulate", {"json": {}}),
        ("POST", "/plans", {"json": {"scenario_id": sid}}),
        ("DELETE", f"/plans/{pid}", {}),
        ("POST", f"/plans/{pid}/upload", {}),
        ("POST", "/vehicles", {"json": {"system_id": 77, "address": "udp:127.0.0.1:14577"}}),
        ("DELETE", "/vehicles/77", {}),
    ]
    for method, path, options in requests:
        merged = {**options, "headers": {**options.get("headers", {}), **headers}}
        response = anon.request(method, path, **merged)
        assert response.status_code == 401, (method, path, response.text)
        assert response.headers["www-authenticate"] == "Bearer"
    assert _state(api, sid) == before


def test_reads_are_open_by_default(anon, scenario):
    assert anon.get(f"/scenarios/{scenario['id']}").status_code == 200
    assert anon.get("/healthz").json() == {"status": "ok"}


def test_generated_token_protected_reads_and_body_limit(tmp_path):
    srv = Server(
        tmp_path,
        token=None,
        env={
            "MISSION_SERVICE_PROTECT_READS": "true",
            "MISSION_SERVICE_MAX_BODY_BYTES": "20000",
            "MISSION_SERVICE_WORKERS": "1",
        },
    ).start()
    try:
        printed = [line for line in srv.lines if "bearer token" in line]
        assert len(printed) == 1
        token = re.search(r"shown once\): (\S+)", printed[0]).group(1)
        with (
            httpx.Client(base_url=srv.url, headers={"Authorization": f"Bearer {token}"}) as api,
            httpx.Client(base_url=srv.url) as anon,
        ):
            assert anon.get("/scenarios").status_code == 401
            assert anon.get("/healthz").status_code == 200 and anon.get("/readyz").status_code == 200
            assert anon.get("/openapi.json").status_code == 200
            assert api.get("/scenarios").json()["count"] == 0
            big = {
                "extent": [10, 10],
                "shape": [80, 80],
                "starts": [[1, 1]],
                "uncertainty": {"shape": [80, 80], "values": [0.5] * 6400},
            }
            response = api.post("/scenarios", json=big)
            assert response.status_code == 413 and "20000" in response.json()["detail"]
            assert response.headers["content-type"] == "application/problem+json"
            assert response.json()["title"] == "Content Too Large"

            def chunks():
                yield b'{"extent": [10, 10], "shape": [40, 40], "starts": [[1, 1]], "background": 0.'
                yield b"0" * 30_000
                yield b"1}"

            streamed = api.post("/scenarios", content=chunks(), headers={"content-type": "application/json"})
            assert streamed.status_code == 413
            assert api.get("/scenarios").json()["count"] == 0
            small = api.post("/scenarios", json={**big, "uncertainty": None, "shape": [8, 8]})
            assert small.status_code == 201
    finally:
        srv.stop()


def test_auth_off_is_explicit_and_warned(tmp_path):
    srv = Server(tmp_path, token=None, env={"MISSION_SERVICE_AUTH": "false", "MISSION_SERVICE_WORKERS": "1"}).start()
    try:
        assert any("auth is off" in line for line in srv.lines)
        assert not any("bearer token" in line for line in srv.lines)
        with httpx.Client(base_url=srv.url) as anon:
            sid = anon.post("/scenarios/generate", json={"seed": 2, "n_drones": 1}).json()["id"]
            accepted = anon.post("/plans", json={"scenario_id": sid, "horizon": 5}).json()
            assert wait_plan(anon, accepted["id"])["status"] == "succeeded"
            schema = anon.get("/openapi.json").json()
            assert "securitySchemes" not in schema.get("components", {})
    finally:
        srv.stop()


def test_serve_refuses_a_placeholder_token(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("MISSION_SERVICE_")}
    env.update(MISSION_SERVICE_TOKEN="changeme", MISSION_SERVICE_DATA_DIR=str(tmp_path))
    done = subprocess.run(
        [sys.executable, "-m", "mission_service.cli", "serve", "--port", "0"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "MISSION_SERVICE_TOKEN" in done.stderr and "placeholder" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_the_app_needs_a_token_unless_auth_is_off(tmp_path):
    with pytest.raises(ValueError, match="no token"):
        create_app(Settings(data_dir=tmp_path))
    assert create_app(Settings(data_dir=tmp_path, auth=False)).title


def test_the_schema_documents_the_rule(api):
    schema = api.get("/openapi.json").json()
    assert schema["components"]["securitySchemes"]["bearerAuth"]["scheme"] == "bearer"
    post = schema["paths"]["/scenarios"]["post"]
    assert post["security"] == [{"bearerAuth": []}] and "401" in post["responses"] and "413" in post["responses"]
    assert "security" not in schema["paths"]["/scenarios"]["get"]
    assert str(uuid.UUID(int=0))  # ids are UUIDs
    assert schema["paths"]["/scenarios/{scenario_id}"]["get"]["parameters"][0]["schema"]["format"] == "uuid"
