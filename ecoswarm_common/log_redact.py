"""Secrets out of log lines: bearer tokens, Authorization headers, WebSocket token
subprotocols, ``token=``/``password=`` pairs are replaced by ``***`` before a handler writes.

uvicorn at DEBUG logs every WebSocket handshake header (``authorization: Bearer …``,
``sec-websocket-protocol: …, bearer.…``); the filter sits on the handlers, so it also covers
records that propagate from other loggers. Used by `ecoswarm gcs` and `ecoswarm companion`.
"""

from __future__ import annotations

import copy
import logging
import re

MASK = "***"
_PATTERNS = (
    # a header line or repr: keep the name and scheme, hide the credentials
    (re.compile(r"(authorization['\"]?\s*[:=,]\s*['\"]?(?:bearer|basic)?\s*)[^\s'\",]+",
                re.IGNORECASE), rf"\g<1>{MASK}"),
    (re.compile(r"\b(bearer[ .])[A-Za-z0-9._~+/=-]+", re.IGNORECASE), rf"\g<1>{MASK}"),
    (re.compile(r"((?:token|password|secret|key)=)[^&\s'\"]+", re.IGNORECASE),
     rf"\g<1>{MASK}"),
)


def redact(text: str) -> str:
    for pattern, repl in _PATTERNS:
        text = pattern.sub(repl, text)
    return text


class RedactSecrets(logging.Filter):
    """Rewrites a record whose message holds a secret; never drops a record. The arguments
    are redacted one by one when they are a tuple (uvicorn's access formatter unpacks them)."""

    def filter(self, record: logging.LogRecord) -> bool:
        try:
            message = record.getMessage()
        except (TypeError, ValueError):  # a broken format: logging reports it itself
            return True
        if redact(message) == message:
            return True
        if isinstance(record.args, tuple) and isinstance(record.msg, str):
            record.msg = redact(record.msg)
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
            try:
                if redact(record.getMessage()) == record.getMessage():
                    return True
            except (TypeError, ValueError):
                pass
        record.msg, record.args = redact(message), ()
        return True


def uvicorn_log_config() -> dict:
    """uvicorn's default logging config with ``RedactSecrets`` on every handler."""
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config.setdefault("filters", {})["redact_secrets"] = {"()": RedactSecrets}
    for handler in config["handlers"].values():
        handler["filters"] = [*handler.get("filters", []), "redact_secrets"]
    return config


def install_on_root() -> None:
    """Add the filter to the root logger's handlers (after ``logging.basicConfig``)."""
    for handler in logging.getLogger().handlers:
        if not any(isinstance(f, RedactSecrets) for f in handler.filters):
            handler.addFilter(RedactSecrets())
