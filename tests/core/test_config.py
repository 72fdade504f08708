"""Settings: environment prefix, refused placeholder tokens, loopback unless TLS and auth, token
files, generated tokens."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from mission_service.core.config import Settings


def test_settings_read_the_prefixed_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("MISSION_SERVICE_PORT", "8123")
    monkeypatch.setenv("MISSION_SERVICE_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("MISSION_SERVICE_PROTECT_READS", "true")
    settings = Settings()
    assert settings.port == 8123
    assert settings.protect_reads is True
    assert settings.database_path == tmp_path / "mission.sqlite3"


def test_the_rejoin_grace_is_read_and_bounded(monkeypatch):
    assert Settings().rejoin_grace_s == 30.0
    monkeypatch.setenv("MISSION_SERVICE_REJOIN_GRACE_S", "12.5")
    assert Settings().rejoin_grace_s == 12.5
    for bad in ("0", "-1", "3601"):
        monkeypatch.setenv("MISSION_SERVICE_REJOIN_GRACE_S", bad)
        with pytest.raises(ValidationError, match="rejoin_grace_s"):
            Settings()


@pytest.mark.parametrize(
    "token", ["changeme", "CHANGEME", "changethis", "secret", "aaaaaaaaaaaaaaaaaaaa", "short-token"]
)
def test_placeholder_and_short_tokens_are_refused(token):
    with pytest.raises(ValidationError, match="token"):
        Settings(token=token)


def test_a_random_token_is_kept():
    assert Settings(token="Zq4-8rT_pL2mX9vB7nK3").token.get_secret_value() == "Zq4-8rT_pL2mX9vB7nK3"


@pytest.fixture
def tls_files(tmp_path):
    """A certificate and key file (their content is uvicorn's business, not the settings')."""
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    cert.write_text("certificate")
    key.write_text("key")
    return cert, key


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.10", "example.com"])
def test_other_hosts_than_loopback_need_tls_and_auth(host, tls_files):
    cert, key = tls_files
    with pytest.raises(ValidationError, match="not loopback: serving there needs TLS"):
        Settings(host=host)
    with pytest.raises(ValidationError, match="needs TLS"):
        Settings(host=host, tls_certfile=cert, tls_keyfile=key, auth=False)
    with pytest.raises(ValidationError, match="both tls_certfile and tls_keyfile"):
        Settings(host=host, tls_certfile=cert)
    with pytest.raises(ValidationError, match="no such TLS file"):
        Settings(host=host, tls_certfile=cert, tls_keyfile=key.with_name("missing.pem"))
    settings = Settings(host=host, tls_certfile=cert, tls_keyfile=key)
    assert settings.tls and settings.auth


def test_the_token_may_come_from_a_file(monkeypatch, tmp_path):
    path = tmp_path / "api_token"
    path.write_text("Zq4-8rT_pL2mX9vB7nK3\n")
    monkeypatch.setenv("MISSION_SERVICE_TOKEN_FILE", str(path))
    assert Settings().token.get_secret_value() == "Zq4-8rT_pL2mX9vB7nK3"
    path.write_text("changeme")
    with pytest.raises(ValidationError, match="placeholder"):
        Settings()
    with pytest.raises(ValidationError, match="cannot read the token file"):
        Settings(token_file=tmp_path / "missing")
    with pytest.raises(ValidationError, match="not both"):
        Settings(token_file=path, token="Zq4-8rT_pL2mX9vB7nK3")


def test_a_token_with_auth_off_is_a_contradiction():
    with pytest.raises(ValidationError, match="auth is off"):
        Settings(auth=False, token="Zq4-8rT_pL2mX9vB7nK3")


def test_a_token_is_generated_only_when_needed():
    fresh, token = Settings().with_generated_token()
    assert token is not None and len(token) >= 32
    assert fresh.token.get_secret_value() == token
    assert Settings(token="Zq4-8rT_pL2mX9vB7nK3").with_generated_token()[1] is None
    assert Settings(auth=False).with_generated_token() == (Settings(auth=False), None)
