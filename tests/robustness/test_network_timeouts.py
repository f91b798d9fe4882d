"""Every network wait has a time limit (issue 12, item 3): a ``--dask tcp://`` peer that accepts the
connection and then says nothing, or says something that is not Dask's protocol, or hangs up, is a clear
:class:`~alliance.errors.ExecutorError` within the connect timeout, never a hang nor an allocation of
what its bytes announce.

Each peer is a tiny socket server in a thread. Each attempt runs in a thread too, so that a hang fails
the test (``HANG``) instead of stopping the suite.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Iterator

import pytest

from alliance import ExecutorError
from alliance.harness import make_executor

#: Seconds after which an attempt that has not ended counts as a hang (the connect timeout is 1 s).
HANG = 30.0

PEERS = {
    "silent": None,  # accepts and says nothing
    "ssh": b"SSH-2.0-OpenSSH_9.6\r\n",  # another protocol: its first bytes read as a length of 3 EiB
    "http": b"HTTP/1.1 400 Bad Request\r\n\r\n",
    "plausible length, then silence": b"\x10\x00\x00\x00\x00\x00\x00\x00nonsense",
    "plausible length, garbage": b"\x10\x00\x00\x00\x00\x00\x00\x00" + bytes(range(16)),
    "hangs up": b"",
}


@pytest.fixture
def peer(request) -> Iterator[str]:
    """A server on a loopback port that greets every connection with ``PEERS[request.param]``."""
    greeting = PEERS[request.param]
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held: list[socket.socket] = []

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:  # closed: the test is over
                return
            if greeting is None:
                held.append(conn)  # keep it open, silent
            elif greeting == b"":
                conn.close()
            else:
                conn.sendall(greeting)
                held.append(conn)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    server.close()
    for conn in held:
        conn.close()


def _attempt(address: str) -> BaseException | None:
    outcome: list[BaseException | None] = []

    def connect() -> None:
        try:
            make_executor(dask=address, connect_timeout=1.0).shutdown()
            outcome.append(None)
        except BaseException as exc:
            outcome.append(exc)

    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    thread.join(HANG)
    assert outcome, f"joining {address} hung for {HANG} s"
    return outcome[0]


@pytest.mark.parametrize("peer", list(PEERS), indirect=True)
def test_a_peer_that_is_not_a_dask_scheduler_is_a_clear_error(peer):
    error = _attempt(peer)
    assert isinstance(error, ExecutorError), f"expected an ExecutorError, got {error!r}"
    message = str(error)
    assert peer in message and "\n" not in message
    assert any(
        words in message for words in ("no Dask scheduler answered", "does not speak Dask", "without a Dask handshake")
    )


def test_a_port_nobody_listens_on_is_a_clear_error():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    error = _attempt(f"tcp://127.0.0.1:{port}")
    assert isinstance(error, ExecutorError) and "no Dask scheduler answered" in str(error)


def test_a_tls_address_without_credentials_is_a_clear_error():
    with pytest.raises(ExecutorError, match="no TLS credentials are configured"):
        make_executor(dask="tls://127.0.0.1:8786", connect_timeout=1.0)


@pytest.mark.parametrize("seconds", [0, -1, float("inf"), True])
def test_bad_connect_timeouts_are_config_errors(seconds):
    from alliance import ConfigError

    with pytest.raises(ConfigError, match="connect_timeout must be"):
        make_executor(dask="tcp://127.0.0.1:8786", connect_timeout=seconds)
