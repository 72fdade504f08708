"""The world's seal on its messages: an HMAC tag, in the sample's attachment, over key and payload.

Zenoh gives a subscriber no sender identity it can trust: a sample's ``source_info`` is
whatever the publisher wrote there (and empty by default), and a liveliness token names a
key, not a session. So the world of a run signs what only it may say (the clock, the
target-moved events) with a key of the run's own, shared with those that read them (the
service, and the run's drones) and no one else: the tag is HMAC-SHA256 over the key expression and the payload,
truncated to :data:`TAG_BYTES`, sent as the sample's attachment. A message copied onto
another key fails the check; one replayed on its own key is refused by its sequence
number (:mod:`mission_service.runs.ingest`).

This is integrity against any other Zenoh client, not secrecy (the payloads stay in the
clear) and not the drones' authentication: that is the router's user/password and access
control (:mod:`protocols.zenoh.access`).

Example
-------
>>> key = bytes(32)
>>> tag = seal(key, "wildfire/s1/clock", b"payload")
>>> verify(key, "wildfire/s1/clock", b"payload", tag), verify(key, "wildfire/s1/target/0", b"payload", tag)
(True, False)
"""

from __future__ import annotations

import hashlib
import hmac

import zenoh

__all__ = ["KEY_BYTES", "TAG_BYTES", "attachment_tag", "seal", "verify"]

KEY_BYTES = 32
TAG_BYTES = 16
"""Bytes of a tag (128 bits of HMAC-SHA256)."""


def _check_key(key: bytes) -> bytes:
    if not isinstance(key, bytes) or len(key) != KEY_BYTES:
        raise ValueError(f"a world key is {KEY_BYTES} bytes")
    return key


def seal(key: bytes, key_expr: str, payload: bytes) -> bytes:
    """The tag of ``payload`` published on ``key_expr`` under ``key``."""
    mac = hmac.new(_check_key(key), str(key_expr).encode() + b"\x00", hashlib.sha256)
    mac.update(payload)
    return mac.digest()[:TAG_BYTES]


def verify(key: bytes, key_expr: str, payload: bytes, tag: bytes | None) -> bool:
    """Whether ``tag`` is ``payload``'s on ``key_expr`` under ``key`` (constant time)."""
    return tag is not None and hmac.compare_digest(seal(key, key_expr, payload), tag)


def attachment_tag(attachment: zenoh.ZBytes | None) -> bytes | None:
    """The tag a sample's attachment may carry: its bytes, or None when it has none or one
    longer than a tag (then never copied)."""
    return None if attachment is None or len(attachment) > TAG_BYTES else attachment.to_bytes()
