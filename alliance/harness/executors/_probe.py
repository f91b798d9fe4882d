"""A bounded look at a Dask scheduler before Dask's client connects: its handshake must come within the timeout
and look like Dask's (Dask's own client waits for it without a limit, and allocates whatever it announces)."""

from __future__ import annotations

import socket
import ssl
import struct
import time

from alliance.errors import ExecutorError

#: Most bytes of the first message a Dask scheduler sends (its handshake: a few hundred bytes): a peer whose
#: first frame header announces more is not speaking Dask's protocol.
_HANDSHAKE_MAX_BYTES = 1 << 20


def _probe_scheduler(address: str, timeout: float, context: ssl.SSLContext | None) -> None:
    """Check, within ``timeout`` seconds, that a Dask scheduler answers at ``address``.

    A Dask server sends its handshake as soon as it accepts a connection: a little-endian 8-byte length,
    then that many bytes of frames holding a small dict (compression, pickle protocol). Dask's own client
    waits for it without a time limit, and allocates whatever the length announces; the probe reads it
    within the timeout (after the TLS handshake for ``tls://``) and decodes it without unpickling.

    Raises:
        ExecutorError: If nothing listens, the handshake does not come within the timeout, or it is not
            Dask's.
    """
    from distributed.protocol import loads
    from distributed.protocol.utils import unpack_frames

    host, _, port = address.split("://", 1)[1].rpartition(":")
    host = host.strip("[]")
    deadline = time.monotonic() + timeout
    not_dask = (
        f"the peer at {address} does not speak Dask's protocol: what it sent is no Dask handshake; check the "
        "address (a Dask scheduler listens on 8786 by default)"
    )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout) as raw:
            stream = context.wrap_socket(raw, server_hostname=host) if context is not None else raw
            with stream:
                (length,) = struct.unpack("<Q", _receive(stream, 8, deadline, address))
                if not 0 < length <= _HANDSHAKE_MAX_BYTES:
                    raise ExecutorError(not_dask)
                payload = _receive(stream, length, deadline, address)
    except TimeoutError as exc:
        raise ExecutorError(
            f"no Dask scheduler answered at {address} within {timeout:g} s: the peer accepted the connection but sent "
            "no Dask handshake (not a Dask scheduler, or one that hangs; for one secured with TLS, use tls://)"
        ) from exc
    except ssl.SSLError as exc:
        raise ExecutorError(f"the TLS handshake with the Dask scheduler at {address} failed: {exc}") from exc
    except OSError as exc:
        raise ExecutorError(f"no Dask scheduler answered at {address}: {exc}") from exc
    try:
        frames, missing = unpack_frames(payload, partial=True)
        handshake = loads(frames, deserialize=False) if not missing else None
    except Exception:
        handshake = None
    if not (isinstance(handshake, dict) and "pickle-protocol" in handshake):
        raise ExecutorError(not_dask)


def _receive(stream: socket.socket, n: int, deadline: float, address: str) -> bytes:
    """Exactly ``n`` bytes from ``stream`` before ``deadline`` (``time.monotonic()``)."""
    data = b""
    while len(data) < n:
        stream.settimeout(max(0.01, deadline - time.monotonic()))
        chunk = stream.recv(n - len(data))
        if not chunk:
            raise ExecutorError(
                f"the peer at {address} closed the connection without a Dask handshake: not a Dask scheduler "
                "(for a scheduler secured with TLS, use tls://)"
            )
        data += chunk
    return data
