"""Secrets never reach a file: anything that looks like a credential is replaced before any
option table is written (config.toml, the report's parameter table, guidance records).

A credential is recognised by its name or by its value, never by a fixed list of option names
(a name one letter off, ``api_keys``, must not slip through):

* a name with a credential word (:data:`SECRET_WORDS`: ``api_key``, ``api_keys``, ``hf-token``,
  ``client_secret``, ``pwd``, ``AuthHeader``), or one that ends in one glued on (``apikey``,
  ``hftoken``, ``dbpassword``);
* a value holding a URL with user information (``https://user:password@host``), or a token in
  a well-known key format (``sk-...``, ``hf_...``, ``ghp_...``, ``AIza...``).

A key given as ``--prior-option api_key=sk-...`` (or ``api_key`` in a config file) is used for
the run but saved only as where it came from, e.g. ``api_key = "<from command line, not saved>"``.
"""

from __future__ import annotations

import re

__all__ = ["SECRET_WORDS", "is_secret", "holds_secret", "redact_text", "redact_options", "NOT_SAVED", "REDACTED"]

# words that mark an option holding a credential
SECRET_WORDS = ("key", "keys", "token", "tokens", "secret", "secrets", "password", "passwords", "passwd", "pwd",
                "passphrase", "credential", "credentials", "auth", "authorization", "bearer", "cookie", "cookies")
# the ends of names with the credential word glued on (``apikey``); a bare "key" ending is not
# one of them: ``monkey`` and ``hotkey`` are no credentials
_GLUED = ("apikey", "apikeys", "accesskey", "secretkey", "privatekey", "token", "tokens", "secret", "secrets",
          "password", "passwords", "passwd", "pwd", "credential", "credentials")
NOT_SAVED = "<from command line, not saved>"
REDACTED = "<redacted>"
# scheme://userinfo@host: the user information of a URL (a password or a token in it)
_USERINFO = re.compile(r"(?i)\b([a-z][a-z0-9+.-]*://)([^/?#@\s]+)@")
# key formats of the providers a prior talks to (OpenAI, Hugging Face, GitHub, Google)
_TOKEN = re.compile(r"\b(sk-[A-Za-z0-9_-]{16,}|hf_[A-Za-z0-9]{16,}|gh[pousr]_[A-Za-z0-9]{20,}|"
                    r"github_pat_[A-Za-z0-9_]{20,}|AIza[0-9A-Za-z_-]{30,})")


def _words(name: str) -> list[str]:
    """The words of a name: split at anything but letters and digits, and at camelCase."""
    spaced = re.sub(r"([a-z0-9])([A-Z])", r"\1 \2", name)
    return [w for w in re.split(r"[^a-z0-9]+", spaced.lower()) if w]


def is_secret(name) -> bool:
    """True for option names like ``api_key``, ``api_keys``, ``hf-token``, ``client_secret``,
    ``password``, ``pwd``, ``apikey``, ``authToken``; false for ``keep_small``, ``monkey_patch``,
    ``author``."""
    name = str(name).strip()
    low = name.lower()
    return any(w in SECRET_WORDS for w in _words(name)) or low.endswith(_GLUED)


def holds_secret(value) -> bool:
    """True when the text ``value`` holds a URL with user information or a well-known key."""
    return isinstance(value, str) and bool(_USERINFO.search(value) or _TOKEN.search(value))


def redact_text(text: str) -> str:
    """``text`` with the user information of every URL and every well-known key replaced."""
    return _TOKEN.sub(REDACTED, _USERINFO.sub(lambda m: m.group(1) + REDACTED + "@", text))


def _redact_item(value):
    """A ``KEY=VALUE`` string (``--prior-option``) with a secret KEY loses its value."""
    if isinstance(value, str) and "=" in value:
        key, _, _ = value.partition("=")
        if is_secret(key):
            return f"{key.strip()}={NOT_SAVED}"
    return value


def redact_options(options, note: str = NOT_SAVED):
    """A copy of ``options`` (dict, list or scalar, nested) with every secret replaced by ``note``
    (by name) or redacted in its text (by value)."""
    if isinstance(options, dict):
        return {k: (note if is_secret(k) and v is not None else redact_options(v, note))
                for k, v in options.items()}
    if isinstance(options, (list, tuple)):
        return type(options)(redact_options(_redact_item(v), note) for v in options)
    if isinstance(options, str):
        return redact_text(options)
    return options
