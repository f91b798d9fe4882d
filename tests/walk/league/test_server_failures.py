"""A bad or silent server is a failed evaluation with a one-line reason, never a hang; a bad address a clear error."""

from __future__ import annotations

import socket
import struct
import threading
import time

import pytest

from alliance.errors import ConfigError
from alliance.walk.league import LeagueTask, robot_spec
from alliance.walk.league.server import parse_addresses


class FakeServer:
    """A loopback listener that answers an agent as ``behaviour`` says: ``silent``, ``garbled`` or ``drops``."""

    def __init__(self, behaviour: str) -> None:
        self.behaviour = behaviour
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.port = self.sock.getsockname()[1]
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        conn, _ = self.sock.accept()
        with conn:
            size = struct.unpack(">I", conn.recv(4))[0]
            conn.recv(size)  # the init
            if self.behaviour == "garbled":
                junk = b"(time (now 0.1))(no torso here)"
                conn.sendall(struct.pack(">I", len(junk)) + junk)
                time.sleep(2)
            elif self.behaviour == "silent":
                time.sleep(3)
            # "drops": close at once

    def close(self) -> None:
        self.sock.close()


@pytest.mark.parametrize(
    ("behaviour", "reason"),
    [
        ("silent", "sent nothing for 0.5 s"),
        ("garbled", "garbled perception from the league server"),
        ("drops", "closed the connection"),
    ],
)
def test_a_bad_server_is_a_failed_evaluation_with_its_reason(league, behaviour, reason):
    fake = FakeServer(behaviour)
    try:
        problem = LeagueTask("K1", league=f"127.0.0.1:{fake.port}", timeout=0.5).problem()
        started = time.monotonic()
        evaluation = problem.function(robot_spec("K1").reference_gait)
        assert time.monotonic() - started < 2.5
    finally:
        fake.close()
    assert evaluation.failed
    assert reason in evaluation.message and "\n" not in evaluation.message


def test_no_server_at_the_address_is_a_failed_evaluation(league):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free once closed
    evaluation = LeagueTask("K1", league=f"127.0.0.1:{port}", timeout=1.0).problem().function([0.5] + [0.0] * 8)
    assert evaluation.failed and "does not answer" in evaluation.message


@pytest.mark.parametrize("text", ["localhost", "localhost:0", "host:port", ":3100"])
def test_a_malformed_address_list_is_refused(text):
    with pytest.raises(ConfigError, match="--league"):
        parse_addresses(text)
