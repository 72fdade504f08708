"""Where an external swarm is, for runs that ask for one without saying.

Read from ``MISSION_SERVICE_SWARM_*`` environment variables (docker/compose.yaml sets them
to its ``swarm`` service), so ``POST /runs {"scenario_id": ..., "swarm": "external"}`` is
enough there; a request's own ``zenoh``, ``mavlink_host``, ``mavlink_base_port`` and
``zenoh_scenario`` win.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from protocols.zenoh.keys import check_scenario
from protocols.zenoh.session import parse_endpoint

if TYPE_CHECKING:
    from mission_service.schemas.runs import RunCreate


class SwarmSettings(BaseSettings):
    """The external swarm's addresses.

    Attributes
    ----------
    zenoh : its Zenoh endpoint (a router, or its world with ``--listen``).
    mavlink_host : the address its autopilots bind; ``{id}`` in it stands for the drone's id,
        for drones on hosts of their own (``drone{id}`` is drone 2 at host ``drone2``).
    mavlink_base_port : drone i's autopilot is on UDP ``base + i``.
    scenario : the scenario name in its Zenoh keys (its ``--scenario``).
    zenoh_config : a Zenoh configuration file the service's session starts from: its
        credentials for a router that requires them (a secret file, never a request's).
    mavlink_key_file : the MAVLink 2 signing key its autopilots require (64 hex digits, a
        secret file: its ``swarm --mavlink-signing-key-file``); None: unsigned.
    world_key_file : the key its world seals the clock and target events with (64 hex
        digits, a secret file: its ``swarm --world-key-file``); the run then takes them from
        the world only. None: from any session the router lets publish them.
    """

    model_config = SettingsConfigDict(env_prefix="MISSION_SERVICE_SWARM_", extra="ignore")

    zenoh: str | None = None
    mavlink_host: str = "127.0.0.1"
    mavlink_base_port: int | None = Field(default=None, ge=1, le=65535)
    scenario: str = "default"
    zenoh_config: Path | None = None
    mavlink_key_file: Path | None = None
    world_key_file: Path | None = None

    @field_validator("zenoh")
    @classmethod
    def _endpoint(cls, value: str | None) -> str | None:
        return None if value is None else parse_endpoint(value)

    @field_validator("scenario")
    @classmethod
    def _key(cls, value: str) -> str:
        return check_scenario(value)


def external_addresses(body: RunCreate, settings: SwarmSettings) -> dict:
    """The external swarm's ``zenoh``, ``mavlink_base_port``, ``mavlink_host`` and
    ``zenoh_scenario``: the request's, else the settings'; ValueError if one is missing."""
    found = {
        "zenoh": body.zenoh or settings.zenoh,
        "mavlink_base_port": body.mavlink_base_port or settings.mavlink_base_port,
        "mavlink_host": body.mavlink_host or settings.mavlink_host,
        "zenoh_scenario": body.zenoh_scenario or settings.scenario,
    }
    missing = [
        f"{name} (or MISSION_SERVICE_SWARM_{setting})"
        for name, setting in (("zenoh", "ZENOH"), ("mavlink_base_port", "MAVLINK_BASE_PORT"))
        if found[name] is None
    ]
    if missing:
        raise ValueError(f"an external swarm needs {' and '.join(missing)}")
    return found


class WatchdogSettings(BaseSettings):
    """When a run gives up on a drone that is alive on Zenoh (its token present) but silent or frozen.

    Read from ``MISSION_SERVICE_RUN_*`` environment variables. A drone flying in the run is
    marked lost, with the reason, when for ``silent_after_s`` sim seconds (and at least
    ``min_wall_s`` wall seconds, so that a high speedup does not make a hiccup a loss) it
    sent no telemetry, or no observation while airborne, or neither moved (half a metre)
    nor passed a mission item while its plan moved it ``plan_moves_m`` or more. The
    team then re-plans without it, as for a drone whose token went; it flies in the run
    again once its token goes and comes back (a restart, a reconnection), never on a
    message alone.

    Attributes
    ----------
    silent_after_s : the bound, sim seconds.
    min_wall_s : its floor, wall seconds (above the Zenoh link lease, 2 s, so a cut link is
        seen as a token gone first).
    plan_moves_m : how far, metres, its plan must move it over the bound for a standstill to
        count as frozen (a drone holding where its plan holds is not).
    """

    model_config = SettingsConfigDict(env_prefix="MISSION_SERVICE_RUN_", extra="ignore")

    silent_after_s: float = Field(default=10.0, gt=0.0, le=3600.0)
    min_wall_s: float = Field(default=3.0, ge=0.5, le=3600.0)
    plan_moves_m: float = Field(default=5.0, gt=0.0, le=10_000.0)

    def wall_bound_s(self, speedup: float) -> float:
        """The bound in wall seconds at ``speedup`` sim seconds per wall second."""
        return max(self.silent_after_s / speedup, self.min_wall_s)
