"""Printing URIs without their secrets (stdlib only, safe to import anywhere)."""

from __future__ import annotations

import re
import urllib.parse

_SECRET_QUERY_KEYS = re.compile(r"(token|password|passwd|secret|key|credential|sig)",
                                re.IGNORECASE)


def redact_uri(uri: str) -> str:
    """The URI with user:password@ and secret-looking query values replaced by ***.

    URIs without credentials come back unchanged (e.g. `sqlite:////abs/path/mlflow.db`).
    """
    try:
        parts = urllib.parse.urlsplit(uri)
    except ValueError:
        return "***"
    pairs = urllib.parse.parse_qsl(parts.query, keep_blank_values=True)
    secret_query = any(_SECRET_QUERY_KEYS.search(k) for k, _ in pairs)
    if "@" not in parts.netloc and not secret_query:
        return uri
    netloc = parts.netloc
    if "@" in netloc:
        netloc = "***@" + netloc.rsplit("@", 1)[1]
    query = "&".join(f"{k}=***" if _SECRET_QUERY_KEYS.search(k) else
                     f"{k}={urllib.parse.quote(v, safe='')}" for k, v in pairs)
    out = f"{parts.scheme}://{netloc}{parts.path}"
    if query:
        out += f"?{query}"
    if parts.fragment:
        out += f"#{parts.fragment}"
    return out
