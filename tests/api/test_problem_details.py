"""Every error answer is RFC 9457 problem details (``application/problem+json``), documented so in
the OpenAPI schema, and small whatever was sent: over a real ``mission-service serve``."""

from __future__ import annotations

import json
import uuid

from mission_service.schemas import PROBLEM_MEDIA_TYPE, Problem

SPEC = {"extent": [20.0, 10.0], "shape": [10, 20], "starts": [[1.0, 1.0]], "background": 1.0}


def _strict_json(text: str) -> dict:
    """``text`` parsed as JSON that has no NaN or Infinity."""

    def refuse(constant: str) -> None:
        raise ValueError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def _problem(response, status: int) -> dict:
    """The problem details of ``response``, checked: media type, members, status."""
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == PROBLEM_MEDIA_TYPE
    body = _strict_json(response.text)
    Problem.model_validate(body)
    assert body["type"] == "about:blank" and body["status"] == status
    assert isinstance(body["title"], str) and body["title"] and isinstance(body["detail"], str) and body["detail"]
    return body


def test_a_missing_resource_is_a_404_problem_naming_it(api):
    missing = uuid.uuid4()
    body = _problem(api.get(f"/scenarios/{missing}"), 404)
    assert body["title"] == "Not Found" and str(missing) in body["detail"] and "errors" not in body


def test_an_invalid_body_is_a_422_problem_listing_the_fields(api):
    body = _problem(api.post("/scenarios", json={**SPEC, "extent": [-1.0, 10.0], "colour": "red"}), 422)
    assert body["title"] == "Unprocessable Content"
    fields = {tuple(e["loc"]): e for e in body["errors"]}
    assert set(fields) == {("body", "extent", 0), ("body", "colour")}
    assert fields[("body", "extent", 0)]["input"] == -1.0 and fields[("body", "colour")]["input"] == "red"
    assert all(e["msg"] for e in body["errors"]) and "2 fields at fault" in body["detail"]


def test_a_service_check_is_a_422_problem_naming_the_field(api):
    body = _problem(api.post("/scenarios/generate", json={"seed": 1, "side": 12}), 422)
    assert body["errors"][0]["loc"] == ["body", "side"] and "body.side" in body["detail"]


def test_a_non_finite_number_is_echoed_as_a_string(api):
    text = '{"extent": [NaN, 10.0], "shape": [10, 20], "starts": [[1.0, 1.0]]}'
    response = api.post("/scenarios", content=text, headers={"content-type": "application/json"})
    body = _problem(response, 422)
    assert body["errors"][0]["loc"] == ["body", "extent", 0] and body["errors"][0]["input"] == "nan"


def test_a_bad_query_is_a_422_problem(api):
    body = _problem(api.get("/scenarios", params={"limit": 0}), 422)
    assert body["errors"][0]["loc"] == ["query", "limit"]


def test_unparsable_json_is_a_422_problem(api):
    response = api.post("/scenarios", content=b"{not json", headers={"content-type": "application/json"})
    assert _problem(response, 422)["errors"][0]["type"] == "json_invalid"


def test_a_conflict_is_a_409_problem(api):
    body = {"system_id": 201, "address": "udp:127.0.0.1:14801"}
    assert api.post("/vehicles", json=body).status_code == 201
    try:
        problem = _problem(api.post("/vehicles", json=body), 409)
        assert problem["title"] == "Conflict" and "201" in problem["detail"]
    finally:
        api.delete("/vehicles/201")


def test_starlettes_own_errors_are_problems_too(api, anon):
    assert _problem(api.get("/no/such/route"), 404)["title"] == "Not Found"
    not_allowed = api.put("/scenarios")
    assert _problem(not_allowed, 405)["title"] == "Method Not Allowed"
    assert "POST" in not_allowed.headers["allow"]
    unauthorised = anon.post("/scenarios", json=SPEC)
    assert _problem(unauthorised, 401)["title"] == "Unauthorized"
    assert unauthorised.headers["www-authenticate"] == "Bearer"


def test_a_60k_character_id_is_not_echoed_back(api):
    response = api.get(f"/scenarios/{'a' * 60_000}")
    body = _problem(response, 422)
    assert len(response.content) < 4096
    assert body["errors"][0]["loc"] == ["path", "scenario_id"] and len(body["errors"][0]["input"]) < 300
    static = api.get(f"/static/{'b' * 60_000}")
    assert len(static.content) < 4096 and "characters)" in _problem(static, 404)["detail"]


def test_a_big_grid_of_bad_values_gets_a_small_answer_naming_the_field(api):
    sid = api.post("/scenarios", json={**SPEC, "shape": [256, 256], "extent": [256.0, 256.0]}).json()["id"]
    before = api.get(f"/scenarios/{sid}/map").json()["version"]
    response = api.put(f"/scenarios/{sid}/map", json={"shape": [256, 256], "values": [-1.0] * 65_536})
    body = _problem(response, 422)
    assert len(response.content) < 4096
    assert body["errors"][0]["loc"] == ["body", "values", 0] and "65536 fields at fault" in body["detail"]
    assert len(body["errors"]) == 20 and "first 20" in body["detail"]
    mismatched = api.put(f"/scenarios/{sid}/map", json={"shape": [256, 256], "values": [1.0] * 65_535})
    body = _problem(mismatched, 422)
    assert len(mismatched.content) < 4096 and "values must hold" in body["detail"]
    assert body["errors"][0]["loc"] == ["body"] and body["errors"][0]["input"] is None
    grid = {"shape": [256, 256], "values": [0.5] * 65_536}
    nested = api.post("/scenarios", json={**SPEC, "uncertainty": grid})
    assert len(nested.content) < 4096 and "uncertainty" in _problem(nested, 422)["detail"]
    assert api.get(f"/scenarios/{sid}/map").json()["version"] == before


def test_the_schema_documents_every_error_as_a_problem(api):
    schema = api.get("/openapi.json").json()
    components = schema["components"]["schemas"]
    assert {"type", "title", "status", "detail"} <= set(components["Problem"]["required"])
    assert components["FieldError"]["required"] == ["loc", "msg", "type"]
    assert "HTTPValidationError" not in components and "ErrorPublic" not in components
    assert schema["paths"]["/readyz"]["get"]["responses"]["503"]["content"] == {
        "application/json": {"schema": {"$ref": "#/components/schemas/Readiness"}}
    }  # a probe's answer, not an error's
    seen = set()
    for path, operations in schema["paths"].items():
        for method, operation in operations.items():
            for code, response in operation["responses"].items():
                if code[0] in "45" and path != "/readyz":
                    seen.add(code)
                    assert response["content"] == {
                        PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}
                    }, (method, path, code)
    assert {"400", "401", "404", "409", "413", "422", "503"} <= seen


def test_a_bug_is_a_500_problem_that_tells_nothing_inside(tmp_path):
    """In process, with a route that fails: the answer is a problem, the exception stays in the log."""
    from fastapi import APIRouter
    from fastapi.testclient import TestClient
    from service_helpers import AUTH, TOKEN

    from mission_service.api.main import create_app
    from mission_service.api.routes import ROUTERS
    from mission_service.core.config import Settings

    failing = APIRouter()

    @failing.get("/fails")
    def fails() -> dict:
        raise RuntimeError("secret internals")

    app = create_app(Settings(data_dir=tmp_path, token=TOKEN, workers=1), routers=(*ROUTERS, failing))
    with TestClient(app, headers=AUTH, raise_server_exceptions=False) as client:
        response = client.get("/fails")
    body = _problem(response, 500)
    assert body["title"] == "Internal Server Error" and "secret" not in response.text
