"""Secrets never reach a file: options named like a credential are replaced before any option
table is written (config.toml, the report's parameter table, guidance records).

A key given as ``--prior-option api_key=sk-...`` (or ``api_key`` in a config file) is used for
the run but saved only as where it came from, e.g. ``api_key = "<from command line, not saved>"``.
"""

from __future__ import annotations

__all__ = ["SECRET_WORDS", "is_secret", "redact_options", "NOT_SAVED"]

# words that mark an option holding a credential
SECRET_WORDS = ("key", "token", "secret", "password", "passwd", "credential", "credentials", "auth")
NOT_SAVED = "<from command line, not saved>"


def is_secret(name) -> bool:
    """True for option names like ``api_key``, ``hf-token``, ``client_secret``, ``password``,
    ``apikey``; false for ``keep_small`` or ``monkey_patch``."""
    low = str(name).strip().lower().replace("-", "_")
    words = low.split("_")
    return any(w in SECRET_WORDS for w in words) or any(
        low.endswith(w) for w in ("apikey", "token", "secret", "password", "passwd"))


def _redact_item(value):
    """A ``KEY=VALUE`` string (``--prior-option``) with a secret KEY loses its value."""
    if isinstance(value, str) and "=" in value:
        key, _, _ = value.partition("=")
        if is_secret(key):
            return f"{key.strip()}={NOT_SAVED}"
    return value


def redact_options(options, note: str = NOT_SAVED):
    """A copy of ``options`` (dict, list or scalar, nested) with every secret replaced by ``note``."""
    if isinstance(options, dict):
        return {k: (note if is_secret(k) and v is not None else redact_options(v, note))
                for k, v in options.items()}
    if isinstance(options, (list, tuple)):
        return type(options)(redact_options(_redact_item(v), note) for v in options)
    return options
