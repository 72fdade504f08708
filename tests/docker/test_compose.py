"""docker/compose.yaml, read as Docker Compose reads it (no Docker engine here): each of our
containers runs a real ``mission-service`` subcommand with valid settings, and the Zenoh
endpoints, MAVLink ports and scenario name agree across the router, the service and the
swarm, with the defaults and with other values from the environment."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from mission_service.cli import build_parser
from mission_service.core.config import Settings
from mission_service.runs.config import SwarmSettings
from protocols.zenoh.session import is_loopback, parse_endpoint

COMPOSE = Path(__file__).parents[2] / "docker" / "compose.yaml"
_VARIABLE = re.compile(r"\$\{(\w+)(?::-([^}]*))?\}")


def _interpolate(value: object, env: dict[str, str]) -> object:
    """Compose's ``${NAME}`` and ``${NAME:-default}`` substitution, through lists and maps."""
    if isinstance(value, str):
        return _VARIABLE.sub(lambda m: env.get(m.group(1)) or (m.group(2) or ""), value)
    if isinstance(value, list):
        return [_interpolate(v, env) for v in value]
    if isinstance(value, dict):
        return {k: _interpolate(v, env) for k, v in value.items()}
    return value


def _environment(service: dict) -> dict[str, str]:
    """A service's environment list as a map (entries without a value pass the host's through)."""
    return dict(entry.split("=", 1) for entry in service.get("environment", []) if "=" in entry)


@pytest.mark.parametrize("env", [{}, {"ZENOH_PORT": "17447", "MAVLINK_BASE_PORT": "24540", "SERVICE_PORT": "9001",
                                      "SWARM_SCENARIO": "ridge", "SWARM_DRONES": "3"}])
def test_services_run_real_subcommands_on_matching_endpoints(env: dict[str, str]) -> None:
    compose = _interpolate(yaml.safe_load(COMPOSE.read_text()), env)
    services = compose["services"]
    assert set(services) == {"zenoh", "service", "swarm"}
    assert all(s["network_mode"] == "host" for s in services.values())

    router = services["zenoh"]
    assert router["image"].startswith("eclipse/zenoh:")
    listen = router["command"][router["command"].index("--listen") + 1]
    assert parse_endpoint(listen) == listen and is_loopback(listen) and "--no-multicast-scouting" in router["command"]

    parser = build_parser()
    serve = parser.parse_args(services["service"]["command"])
    swarm = parser.parse_args(services["swarm"]["command"])
    assert (serve.command, swarm.command) == ("serve", "swarm")
    for ours in ("service", "swarm"):
        context = (COMPOSE.parent / services[ours]["build"]["context"]).resolve()
        assert context == COMPOSE.parents[1].resolve() and (context / services[ours]["build"]["dockerfile"]).is_file()

    variables = _environment(services["service"])
    settings = Settings(host=serve.host, port=serve.port, data_dir=serve.data_dir, auth=False)
    wanted = SwarmSettings(**{k.removeprefix("MISSION_SERVICE_SWARM_").lower(): v for k, v in variables.items()
                              if k.startswith("MISSION_SERVICE_SWARM_")})
    assert "MISSION_SERVICE_TOKEN" in services["service"]["environment"]  # passed through from the host, if set
    assert settings.port == int(env.get("SERVICE_PORT", 8000)) and str(settings.port) in str(
        services["service"]["healthcheck"]["test"])
    assert swarm.zenoh == wanted.zenoh == listen and not swarm.listen  # both are clients of the router
    assert swarm.mavlink_base_port == wanted.mavlink_base_port == int(env.get("MAVLINK_BASE_PORT", 14540))
    assert swarm.mavlink_host == wanted.mavlink_host == "127.0.0.1"
    assert swarm.scenario == wanted.scenario == env.get("SWARM_SCENARIO", "default")
    assert swarm.drones == int(env.get("SWARM_DRONES", 5)) and swarm.world
    assert {"mission-data:/data"} == set(services["service"]["volumes"]) and "mission-data" in compose["volumes"]
