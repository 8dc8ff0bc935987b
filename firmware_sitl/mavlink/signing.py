"""MAVLink 2 signing for the SITL: the role-neutral logic lives in :mod:`ecoswarm_common.signing`
(shared with the companion and the GCS); this module re-exports it for the SITL's code."""

from __future__ import annotations

from ecoswarm_common.signing import (
    EPOCH_2015_S,
    NEW_STREAM_SLACK,
    UNSIGNED_ALLOWED,
    SignatureChecker,
    SigningError,
    configure_outgoing,
    now_timestamp,
    parse_key,
    refresh_timestamp,
)

__all__ = ["EPOCH_2015_S", "NEW_STREAM_SLACK", "UNSIGNED_ALLOWED", "SignatureChecker",
           "SigningError", "configure_outgoing", "now_timestamp", "parse_key",
           "refresh_timestamp"]
