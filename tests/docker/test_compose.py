"""docker/compose.yaml, read as Docker Compose reads it (no engine needed): each container runs a
real ``mission-service`` subcommand as a non-root host of its own on the stack's network, and
the Zenoh endpoint, MAVLink ports, scenario and secrets agree across the router, the service,
the world and the drones, with the defaults and with other values from the environment.
test_compose_failures.py runs the stack for real."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from mission_service.cli import build_parser
from mission_service.runs.config import SwarmSettings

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


def _args(service: dict) -> list[str]:
    """The mission-service arguments a service runs: its entrypoint past the program, then its command."""
    entry = service.get("entrypoint", ["mission-service"])
    assert entry[0] == "mission-service"
    return [*entry[1:], *service.get("command", [])]


@pytest.mark.parametrize("env", [{}, {"SERVICE_PORT": "9001", "SWARM_SCENARIO": "ridge", "SWARM_SEED": "3"}])
def test_services_run_real_subcommands_as_separate_hosts(env: dict[str, str]) -> None:
    compose = _interpolate(yaml.safe_load(COMPOSE.read_text()), env)
    services = compose["services"]
    drones = [f"drone{i}" for i in range(5)]
    assert set(services) == {"zenoh", "service", "world", *drones}
    parser = build_parser()
    parsed = {name: parser.parse_args(_args(service)) for name, service in services.items()}
    for name, service in services.items():
        assert "network_mode" not in service and service["networks"] == ["swarm"]
        assert service["user"] == "1000:1000" and service["healthcheck"]["test"][0] == "CMD"
        assert name == "zenoh" or service["depends_on"] == {"zenoh": {"condition": "service_healthy"}}
        context = (COMPOSE.parent / service["build"]["context"]).resolve()
        assert context == COMPOSE.parents[1].resolve() and (context / service["build"]["dockerfile"]).is_file()
        for secret in service.get("secrets", []):
            assert (secret["source"] if isinstance(secret, dict) else secret) in compose["secrets"]

    router = parsed["zenoh"]
    assert router.command == "zenoh-router" and router.users == Path("/run/secrets/zenoh_users")
    assert router.listen == ["tcp/0.0.0.0:7447"] and router.drones == 5
    serve = parsed["service"]
    assert serve.command == "serve" and serve.host == "0.0.0.0" and str(serve.tls_certfile).startswith("/run/secrets/")
    assert services["service"]["ports"] == [f"127.0.0.1:{env.get('SERVICE_PORT', 8443)}:8443"]
    variables = services["service"]["environment"]
    assert (
        variables["MISSION_SERVICE_TOKEN_FILE"] == "/run/secrets/api_token" and "MISSION_SERVICE_TOKEN" not in variables
    )
    wanted = SwarmSettings(
        **{
            k.removeprefix("MISSION_SERVICE_SWARM_").lower(): v
            for k, v in variables.items()
            if k.startswith("MISSION_SERVICE_SWARM_")
        }
    )
    scenario = env.get("SWARM_SCENARIO", "default")
    assert router.scenario == wanted.scenario == scenario and wanted.mavlink_host == "drone{id}"
    for name in ["world", *drones]:
        swarm = parsed[name]
        assert swarm.command == "swarm" and swarm.zenoh == wanted.zenoh == "tcp/zenoh:7447" and not swarm.listen
        assert swarm.scenario == scenario and swarm.seed == int(env.get("SWARM_SEED", 0)) and swarm.drones == 5
        assert swarm.mavlink_base_port == wanted.mavlink_base_port and swarm.zenoh_config.parent == Path("/run/secrets")
        assert swarm.mavlink_signing_key_file == wanted.mavlink_key_file == Path("/run/secrets/mavlink_key")
        assert swarm.world_key_file == wanted.world_key_file == Path("/run/secrets/world_key")
    assert parsed["world"].world and parsed["world"].ids == ()
    assert [(parsed[d].ids, parsed[d].world) for d in drones] == [((i,), False) for i in range(5)]
    assert services["service"]["volumes"] == ["mission-data:/data"] and "mission-data" in compose["volumes"]


def test_the_zenohd_override_runs_the_same_configuration() -> None:
    override = yaml.safe_load((COMPOSE.parent / "compose.zenohd.yaml").read_text())["services"]["zenoh"]
    assert override["image"].startswith("eclipse/zenoh:") and override["command"][:2] == [
        "-c",
        "/etc/zenoh/router.json5",
    ]
    assert override["user"] != "0" and "healthcheck" in override
