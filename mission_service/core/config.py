"""Settings of the HTTP service, read from ``MISSION_SERVICE_*`` environment variables.

Every field can be set as ``MISSION_SERVICE_<NAME>`` (e.g. ``MISSION_SERVICE_PORT=8080``);
``mission-service serve`` options override them. A placeholder token ("changeme", ...)
or one shorter than 16 characters is refused; without any token and with ``auth`` on,
``serve`` generates one and prints it once. The token may come from a file
(``MISSION_SERVICE_TOKEN_FILE``, e.g. a compose secret). The service listens on loopback
unless told another address explicitly, and then only over TLS (``tls_certfile`` and
``tls_keyfile``) with the token check on.
"""

from __future__ import annotations

import ipaddress
import secrets
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

PLACEHOLDER_TOKENS = frozenset(
    {
        "changeme",
        "changethis",
        "change-me",
        "change_me",
        "secret",
        "token",
        "password",
        "default",
        "test",
        "example",
        "admin",
        "xxx",
    }
)
MIN_TOKEN_LENGTH = 16


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only (127.0.0.0/8, ::1 or localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Configuration of ``mission-service serve``.

    Attributes
    ----------
    host : address to listen on (127.0.0.1 by default); another than loopback needs TLS and auth.
    port : TCP port; 0 picks a free one (``serve`` prints the address it got).
    data_dir : folder of the SQLite database ``mission.sqlite3``.
    token : bearer token that state-changing requests must carry.
    token_file : a file holding the token (its surrounding whitespace dropped), instead of ``token``.
    tls_certfile, tls_keyfile : PEM certificate (chain) and private key: serve HTTPS.
    auth : False turns the token check off entirely (an explicit choice).
    protect_reads : also require the token for reads (GET), except the health checks.
    workers : worker processes for plans and smoke simulations.
    worker_nice : niceness added to the workers, so the API stays responsive under load.
    max_body_bytes : largest request body, bytes (413 above).
    max_upload_cells : largest grid or forecast upload, in cells (frames x ny x nx).
    mavlink_timeout_s, mavlink_retries : MAVLink mission-protocol timeout per step and retries.
    upload_timeout_s : longest a plan upload to the vehicles may take, seconds.
    rejoin_grace_s : how long a run with every drone lost waits for one to come back (a Zenoh
        router's restart) before it fails, wall seconds; a run never finishes without a drone.
    sse_max_s : longest an event stream stays open, seconds.
    log_level : uvicorn's log level.
    """

    model_config = SettingsConfigDict(env_prefix="MISSION_SERVICE_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    data_dir: Path = Path("mission-data")
    token: SecretStr | None = None
    token_file: Path | None = None
    tls_certfile: Path | None = None
    tls_keyfile: Path | None = None
    auth: bool = True
    protect_reads: bool = False
    workers: int = Field(default=2, ge=1, le=32)
    worker_nice: int = Field(default=10, ge=0, le=19)
    max_body_bytes: int = Field(default=64 * 2**20, ge=1024)
    max_upload_cells: int = Field(default=20_000_000, ge=64)
    mavlink_timeout_s: float = Field(default=1.5, gt=0, le=60)
    mavlink_retries: int = Field(default=5, ge=0, le=20)
    upload_timeout_s: float = Field(default=60.0, gt=0, le=3600)
    rejoin_grace_s: float = Field(default=30.0, gt=0, le=3600)
    sse_max_s: float = Field(default=900.0, gt=0)
    log_level: Literal["critical", "error", "warning", "info", "debug"] = "info"

    @model_validator(mode="before")
    @classmethod
    def _token_from_file(cls, data: dict) -> dict:
        path = data.get("token_file") if isinstance(data, dict) else None
        if path:
            if data.get("token"):
                raise ValueError("set the token or a token file, not both")
            try:
                data = {**data, "token": Path(path).read_text().strip()}
            except OSError as exc:
                raise ValueError(f"cannot read the token file {path}: {exc.strerror}") from None
        return data

    @field_validator("token")
    @classmethod
    def _no_placeholder(cls, value: SecretStr | None) -> SecretStr | None:
        if value is None:
            return None
        text = value.get_secret_value()
        if text.strip().lower() in PLACEHOLDER_TOKENS or len(set(text)) < 4:
            raise ValueError("token is a placeholder; set a random one (e.g. `openssl rand -base64 32`)")
        if len(text) < MIN_TOKEN_LENGTH:
            raise ValueError(f"token must be at least {MIN_TOKEN_LENGTH} characters")
        return value

    @model_validator(mode="after")
    def _token_only_with_auth(self) -> Settings:
        if not self.auth and self.token is not None:
            raise ValueError("a token is set but auth is off: unset MISSION_SERVICE_TOKEN or turn auth on")
        return self

    @model_validator(mode="after")
    def _remote_only_over_tls_with_auth(self) -> Settings:
        if (self.tls_certfile is None) != (self.tls_keyfile is None):
            raise ValueError("TLS needs both tls_certfile and tls_keyfile")
        for path in (self.tls_certfile, self.tls_keyfile):
            if path is not None and not path.is_file():
                raise ValueError(f"no such TLS file {path}")
        if not is_loopback(self.host) and (self.tls_certfile is None or not self.auth):
            raise ValueError(
                f"host {self.host!r} is not loopback: serving there needs TLS "
                "(tls_certfile and tls_keyfile) and auth on"
            )
        return self

    @property
    def tls(self) -> bool:
        """Whether the service speaks HTTPS."""
        return self.tls_certfile is not None

    @property
    def database_path(self) -> Path:
        """The SQLite file in the data directory."""
        return self.data_dir / "mission.sqlite3"

    def with_generated_token(self) -> tuple[Settings, str | None]:
        """These settings with a fresh random token when auth is on and none is set.

        Returns the settings and the generated token (None when none was generated).
        """
        if not self.auth or self.token is not None:
            return self, None
        token = secrets.token_urlsafe(32)
        return self.model_copy(update={"token": SecretStr(token)}), token
