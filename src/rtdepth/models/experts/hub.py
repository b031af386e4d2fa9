"""Is the Hugging Face hub reachable? Decided once per process and quickly, so that loading a hub id without
network fails (or falls back to the local cache) at once instead of after the hub client's retries.

``HF_HUB_OFFLINE`` (any value but ``""``, ``0``, ``false``) means offline without asking. Otherwise one HEAD
request goes to the endpoint (``HF_ENDPOINT``, default ``https://huggingface.co``) in a daemon thread, bounded
by :data:`PROBE_TIMEOUT_S` (name resolution included); any HTTP answer, even an error status, means online.

>>> hub_offline_reason({"HF_HUB_OFFLINE": "1"})
'HF_HUB_OFFLINE=1 is set'
"""

from __future__ import annotations

import os
import threading
import urllib.error
import urllib.request
from typing import Mapping

PROBE_TIMEOUT_S = 3.0
"""Longest wait for the hub's answer before it counts as unreachable (one request, no retries)."""

DEFAULT_ENDPOINT = "https://huggingface.co"
_PROBED: dict[str, str | None] = {}
_LOCK = threading.Lock()


def offline_flag(env: Mapping[str, str] | None = None) -> str | None:
    """The value of ``HF_HUB_OFFLINE`` when it asks for offline mode, else None."""
    value = (os.environ if env is None else env).get("HF_HUB_OFFLINE", "")
    return None if value.strip() in ("", "0", "false", "False", "FALSE", "no") else value


def hub_endpoint(env: Mapping[str, str] | None = None) -> str:
    """The hub the client talks to: ``HF_ENDPOINT`` or the public hub."""
    return ((os.environ if env is None else env).get("HF_ENDPOINT") or DEFAULT_ENDPOINT).rstrip("/")


def probe(endpoint: str, timeout: float = PROBE_TIMEOUT_S) -> str | None:
    """None when ``endpoint`` answers an HTTP HEAD within ``timeout`` seconds, else why it did not."""
    result: list[str | None] = []

    def ask() -> None:
        try:
            urllib.request.urlopen(urllib.request.Request(endpoint, method="HEAD"), timeout=timeout).close()
            result.append(None)
        except urllib.error.HTTPError:  # it answered (4xx/5xx): reachable
            result.append(None)
        except Exception as err:  # URLError (DNS, refused), socket timeout, TLS errors
            reason = getattr(err, "reason", err)
            result.append(f"{type(reason).__name__}: {reason}" if str(reason) else type(reason).__name__)

    thread = threading.Thread(target=ask, name="rtdepth-hub-probe", daemon=True)
    thread.start()
    thread.join(timeout)
    if not result:
        return f"no answer within {timeout:g} s"
    return result[0]


def hub_offline_reason(env: Mapping[str, str] | None = None, timeout: float = PROBE_TIMEOUT_S) -> str | None:
    """Why the hub cannot be used now (``HF_HUB_OFFLINE`` set, or the endpoint unreachable), or None.

    The probe's answer is kept for the process, per endpoint: a second expert does not wait again.
    """
    flag = offline_flag(env)
    if flag is not None:
        return f"HF_HUB_OFFLINE={flag} is set"
    endpoint = hub_endpoint(env)
    with _LOCK:
        if endpoint not in _PROBED:
            why = probe(endpoint, timeout)
            _PROBED[endpoint] = None if why is None else f"the hub at {endpoint} cannot be reached ({why})"
        return _PROBED[endpoint]
