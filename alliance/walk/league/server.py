"""League servers: started and owned by the project (``--league auto``), or the user's (``--league HOST:PORT,...``).

**Owned servers.** Each process that runs episodes (the driver, a pool worker; each thread of a Dask worker)
starts its own ``rcssservermj`` the first time it needs one, on free loopback ports, in a scratch folder of its own
(the server writes ``console.log`` into its working folder), with::

    rcssservermj --host 127.0.0.1 --aport A --mport M --no-realtime --sync --no-render

(sync: each cycle the server waits for the agent's answer before it steps; it sends a cycle's perception before it
steps with the answer to the previous one, so an answer takes effect one cycle after the perception it answers,
which the in-process path copies; 20-25% faster here than ``--sequential``, which has no such delay). It is ready
once its log (``console.log``) says its update loop runs, and a tenth of a second more: the 0.2.1 server crashes if
an agent joins before its first step (and its monitor port is no way to ask: the server's simulation thread dies
when a monitor that connected goes away at the wrong moment). A server that dies is started again
(:func:`local_server`). None outlives its process: it is stopped at exit, and on Linux the kernel kills it when the
thread that started it ends, its process killed by SIGKILL included (``PR_SET_PDEATHSIG``); it runs in a process
group of its own, so that a Ctrl-C at the terminal is its owner's to handle.

**The user's servers.** ``HOST:PORT`` names an agent port of a server started with ``--sync`` and
``--no-realtime``; one episode at a time uses it: a process takes a lock file per address (:func:`claimed`).

Wire format (both directions): each message is its length as 4 bytes, big-endian, then an S-expression.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import fcntl
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from alliance.errors import ConfigError, LeagueError
from alliance.walk.league.install import LeagueInstall

__all__ = [
    "Address",
    "Connection",
    "LeagueServer",
    "claimed",
    "local_server",
    "parse_addresses",
    "stop_local_servers",
]

#: Seconds a server may take to answer after it is started.
START_TIMEOUT = 30.0
_MAX_MESSAGE = 1 << 24  # bytes: a perception is about 2 kB
#: What the server logs just before its first cycle, and the time its first cycle is given after it, s.
_READY_LINE = b"simulation update loop"
_FIRST_STEP = 0.1


@dataclass(frozen=True)
class Address:
    """A server's agent port."""

    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def parse_addresses(text: str) -> tuple[Address, ...]:
    """``HOST:PORT,...`` as addresses.

    Raises:
        ConfigError: On an empty list, a missing or malformed port.

    Example:
        >>> [str(a) for a in parse_addresses("127.0.0.1:3100, localhost:3200")]
        ['127.0.0.1:3100', 'localhost:3200']
        >>> parse_addresses("localhost")
        Traceback (most recent call last):
        ...
        alliance.errors.ConfigError: --league: expected 'auto' or HOST:PORT[,HOST:PORT...], got 'localhost' (no port)
    """
    found = []
    for part in (p.strip() for p in text.split(",")):
        host, sep, port = part.rpartition(":")
        if not sep or not host:
            raise ConfigError(f"--league: expected 'auto' or HOST:PORT[,HOST:PORT...], got {part!r} (no port)")
        if not port.isdigit() or not 0 < int(port) < 65535:
            raise ConfigError(f"--league: the port of {part!r} must be a whole number in [1, 65534]")
        found.append(Address(host, int(port)))
    return tuple(found)


class Connection:
    """One agent's connection to a server, every receive bounded by ``timeout`` seconds.

    Raises (from its methods):
        LeagueError: When the server does not answer in time, closes the connection or sends a malformed frame.
    """

    def __init__(self, address: Address, timeout: float) -> None:
        self.address = address
        self.timeout = timeout
        try:
            self._sock = socket.create_connection((address.host, address.port), timeout=timeout)
        except OSError as exc:
            raise LeagueError(f"the league server at {address} does not answer: {exc}") from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def send(self, message: bytes) -> None:
        try:
            self._sock.sendall(struct.pack(">I", len(message)) + message)
        except OSError as exc:
            raise LeagueError(f"the league server at {self.address} dropped the connection: {exc}") from None

    def _exactly(self, n: int) -> bytes:
        buffer = bytearray()
        while len(buffer) < n:
            try:
                chunk = self._sock.recv(n - len(buffer))
            except TimeoutError:
                raise LeagueError(f"the league server at {self.address} sent nothing for {self.timeout:g} s") from None
            except OSError as exc:
                raise LeagueError(f"the league server at {self.address} dropped the connection: {exc}") from None
            if not chunk:
                raise LeagueError(f"the league server at {self.address} closed the connection")
            buffer += chunk
        return bytes(buffer)

    def receive(self) -> bytes:
        (size,) = struct.unpack(">I", self._exactly(4))
        if size > _MAX_MESSAGE:
            raise LeagueError(f"the league server at {self.address} sent a frame of {size} bytes: not a perception")
        return self._exactly(size)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _free_ports(n: int) -> list[int]:
    socks = []
    try:
        for _ in range(n):
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _die_with_parent() -> None:  # runs in the child between fork and exec
    os.setpgid(0, 0)  # its own process group: a Ctrl-C at the terminal is the driver's to handle
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


class LeagueServer:
    """One ``rcssservermj`` owned by this process (module docstring).

    Args:
        install: The installation to run.

    Raises:
        LeagueError: If it does not start or does not answer within :data:`START_TIMEOUT`.
    """

    def __init__(self, install: LeagueInstall) -> None:
        self.install = install
        self._folder = Path(tempfile.mkdtemp(prefix="alliance-league-"))
        aport, mport = _free_ports(2)
        self.address = Address("127.0.0.1", aport)
        command = [
            str(install.executable),
            "--host",
            "127.0.0.1",
            "--aport",
            str(aport),
            "--mport",
            str(mport),
            "--no-realtime",
            "--sync",
            "--no-render",
        ]
        self._log = open(self._folder / "server.err", "wb")  # noqa: SIM115 (closed in stop)
        try:
            self.process = subprocess.Popen(
                command,
                cwd=self._folder,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=self._log,
                preexec_fn=_die_with_parent,
            )
        except OSError as exc:
            self.stop()
            raise LeagueError(f"the league server {install.executable} cannot be started: {exc}") from None
        try:
            self._wait_ready()
        except LeagueError:
            self.stop()
            raise

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + START_TIMEOUT
        log = self._folder / "console.log"
        while True:
            if self.process.poll() is not None:
                raise LeagueError(
                    f"the league server exited with status {self.process.returncode} as it started: {self._last_error()}"
                )
            with contextlib.suppress(OSError):
                if _READY_LINE in log.read_bytes():
                    time.sleep(_FIRST_STEP)
                    return
            if time.monotonic() > deadline:
                raise LeagueError(f"the league server did not answer within {START_TIMEOUT:g} s of starting")
            time.sleep(0.02)

    def _last_error(self) -> str:
        with contextlib.suppress(OSError):
            lines = (self._folder / "server.err").read_text("utf-8", "replace").strip().splitlines()
            if lines:
                return lines[-1]
        return "no message"

    @property
    def alive(self) -> bool:
        """Whether the process still runs."""
        return self.process.poll() is None if hasattr(self, "process") else False

    def stop(self) -> None:
        """Stop the server (SIGTERM, then SIGKILL after 2 s) and remove its folder."""
        process = getattr(self, "process", None)
        if process is not None and process.poll() is None:
            process.terminate()
            try:
                process.wait(2.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        if hasattr(self, "_log"):
            self._log.close()
        shutil.rmtree(self._folder, ignore_errors=True)


_LOCK = threading.Lock()
_SERVERS: dict[tuple[int, int, Path], LeagueServer] = {}


def local_server(install: LeagueInstall, *, fresh: bool = False) -> LeagueServer:
    """This thread's own server for ``install``, started on first use and again if it died (or ``fresh``).

    One per thread: a Dask worker runs episodes on several threads at once, and a server hosts one episode at a time.
    """
    key = (os.getpid(), threading.get_ident(), install.executable)
    with _LOCK:
        server = _SERVERS.get(key)
        if server is not None and (fresh or not server.alive):
            server.stop()
            server = None
        if server is None:
            server = _SERVERS[key] = LeagueServer(install)
        return server


def stop_local_servers() -> None:
    """Stop every server this process started."""
    with _LOCK:
        for key, server in list(_SERVERS.items()):
            if key[0] == os.getpid():
                server.stop()
            del _SERVERS[key]


atexit.register(stop_local_servers)


@contextlib.contextmanager
def claimed(addresses: Sequence[Address]) -> Iterator[Address]:
    """One of ``addresses`` that no other process of this machine is using, held for the ``with`` block.

    Each address has a lock file in the temporary folder; a free one is taken at once, else the first is waited for.
    """
    folder = Path(tempfile.gettempdir())
    handles = []
    try:
        for i, address in enumerate((*addresses, addresses[0])):
            safe = f"{address.host}-{address.port}".replace("/", "_")
            handle = open(folder / f"alliance-league-{safe}.lock", "a+b")  # noqa: SIM115 (closed below)
            handles.append(handle)
            last = i == len(addresses)
            try:
                fcntl.flock(handle, fcntl.LOCK_EX if last else fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue
            yield addresses[i % len(addresses)]
            return
    finally:
        for handle in handles:
            handle.close()
