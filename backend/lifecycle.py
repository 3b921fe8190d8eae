"""Lifecycle events as one structured log line each (logfmt: ``event=session.paused session=3
reason="rig rig1 offline"``), and the filter that keeps the API token out of every log line.

Sessions (created, started, paused, resumed, stopped, failed), rigs (online, offline, conflict) and each
emergency stop (with the milliseconds until the rig acknowledged ``safe``) are logged through
``lifecycle``; ``ERLAB_LOG_LEVEL`` sets what is shown."""

from __future__ import annotations

import copy
import logging
import re
from typing import Any
from urllib.parse import unquote_plus

log = logging.getLogger("erlab.lifecycle")

_TOKEN_IN_TEXT = re.compile(r"(?i)(token=)[^&\s\"']+|(Bearer\s+)[A-Za-z0-9._~+/=-]+")
_QUERY_PAIR = re.compile(r"([?&;])([^=&;\s\"'#]+)=([^&;\s\"'#]*)")


def _decoded(key: str) -> str:
    """A query key as the server reads it: percent-decoded (``tok%65n`` is ``token``), repeatedly."""
    for _ in range(3):
        plain = unquote_plus(key)
        if plain == key:
            break
        key = plain
    return key.strip().lower()


def redact(text: str) -> str:
    """The text with every token value (``token=…`` in a query, whatever its key's percent-encoding, and
    ``Bearer …``) replaced by ``***``."""
    text = _TOKEN_IN_TEXT.sub(lambda m: (m.group(1) or m.group(2)) + "***", text)
    return _QUERY_PAIR.sub(
        lambda m: f"{m.group(1)}{m.group(2)}=***" if _decoded(m.group(2)) == "token" else m.group(0), text
    )


def _value(v: Any) -> str:
    text = str(v)
    if text == "" or any(c in text for c in ' ="\\'):
        return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return text


def format_event(event: str, **fields: Any) -> str:
    return " ".join([f"event={event}", *(f"{k}={_value(v)}" for k, v in fields.items() if v is not None)])


def lifecycle(event: str, *, level: str = "info", **fields: Any) -> None:
    """Log one lifecycle event as a single logfmt line."""
    log.log(logging.getLevelName(level.upper()), "%s", format_event(event, **fields))


class RedactTokens(logging.Filter):
    """Rewrites a record's message so no token survives: uvicorn's access lines carry the query string
    (``/?token=…`` of the login URL, a WebSocket's ``?token=…``)."""

    def filter(self, record: logging.LogRecord) -> bool:
        # redact the parts, not the formatted message: uvicorn's access formatter unpacks record.args
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: redact(v) if isinstance(v, str) else v for k, v in record.args.items()}
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        return True


def uvicorn_log_config(level: str = "info") -> dict[str, Any]:
    """uvicorn's own logging configuration with the token filter on every handler, and the lab's loggers
    (``erlab.*``: lifecycle lines, warnings) on stderr at ``level``."""
    from uvicorn.config import LOGGING_CONFIG

    config: dict[str, Any] = copy.deepcopy(LOGGING_CONFIG)
    config["filters"] = {"redact": {"()": "backend.lifecycle.RedactTokens"}}
    for handler in config["handlers"].values():
        handler["filters"] = ["redact"]
    config["handlers"]["lab"] = {
        "class": "logging.StreamHandler",
        "stream": "ext://sys.stderr",
        "formatter": "lab",
        "filters": ["redact"],
    }
    config["formatters"]["lab"] = {"format": "%(asctime)s %(levelname)s %(name)s %(message)s"}
    config["loggers"]["erlab"] = {"handlers": ["lab"], "level": level.upper(), "propagate": False}
    config["loggers"]["backend"] = {"handlers": ["lab"], "level": level.upper(), "propagate": False}
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        config["loggers"][name]["level"] = level.upper()
    return config
