"""A local Dask cluster (``--dask local:N``) admits only this run (issue 12, item 5): it talks TLS with
temporary credentials, so another local process can neither join it nor run code on its workers, and it
serves no dashboard nor any other HTTP route unless asked for."""

from __future__ import annotations

import json
import socket
import urllib.error
import urllib.request
from collections.abc import Iterator

import pytest

from alliance import ConfigError, ExecutorError
from alliance.harness import DaskLocalExecutor, make_executor
from alliance.harness.executors import DaskRemoteExecutor


@pytest.fixture(scope="module")
def cluster() -> Iterator[DaskLocalExecutor]:
    with make_executor(dask="local:1") as executor:
        yield executor


def test_every_address_of_the_cluster_is_tls_on_loopback(cluster):
    info = cluster.client.scheduler_info(n_workers=-1)
    addresses = [info["address"], *info["workers"]]
    assert all(a.startswith("tls://127.0.0.1:") for a in addresses), addresses
    assert cluster.cluster.security.require_encryption


def test_another_process_cannot_join_it(cluster):
    import ssl

    from distributed import Client
    from distributed.comm.core import FatalCommClosedError
    from distributed.security import Security

    address = cluster.client.scheduler.address
    clients = set(cluster.cluster.scheduler.clients)
    # with credentials of its own (another certificate authority): the TLS handshake fails on our certificate
    with pytest.raises(
        ExecutorError,
        match=r"the TLS handshake with the Dask scheduler at tls://.* failed: .*"
        r"certificate verify failed",
    ):
        DaskRemoteExecutor(address, connect_timeout=2.0, security=Security.temporary())
    # without TLS at all
    with pytest.raises(ExecutorError, match="does not speak Dask|no Dask scheduler answered|without a Dask handshake"):
        make_executor(dask=address.replace("tls://", "tcp://"), connect_timeout=2.0)
    # nor with Dask's own client, around our checks: refused for the certificate, not for a timeout
    with pytest.raises(FatalCommClosedError, match="TLS certificate does not match") as refused:
        Client(address, timeout=2, security=Security.temporary()).close()
    assert isinstance(refused.value.__cause__, ssl.SSLCertVerificationError)
    assert set(cluster.cluster.scheduler.clients) == clients, "no other client was admitted"
    assert cluster.submit(sum, [1, 2]).result(timeout=30) == 3, "the cluster still serves its own client"


def test_no_dashboard_and_no_http_routes(cluster):
    port = cluster.cluster.scheduler.http_server.port
    with pytest.raises(OSError):  # the scheduler's HTTP server (8787 by default) is stopped
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
    for worker in cluster.client.scheduler_info(n_workers=-1)["workers"].values():
        worker_port = worker["services"]["dashboard"]
        base = f"http://127.0.0.1:{worker_port}"
        for route in ("/health", "/metrics", "/statics/", "/status"):
            with pytest.raises(urllib.error.HTTPError) as info:
                urllib.request.urlopen(base + route, timeout=5)
            assert info.value.code == 404
        with urllib.request.urlopen(base + "/sitemap.json", timeout=5) as sitemap:  # Tornado's, listing the routes
            assert json.load(sitemap)["paths"] == ["/sitemap.json"]


def test_a_dashboard_is_for_a_local_cluster_only():
    with pytest.raises(ConfigError, match="dashboard"):
        make_executor(workers=2, dashboard_address="127.0.0.1:8787")
    with pytest.raises(ConfigError, match="dashboard"):
        make_executor(dask="tcp://127.0.0.1:8786", dashboard_address="127.0.0.1:8787")


def test_a_dashboard_when_asked_for():
    with make_executor(dask="local:1", dashboard_address="127.0.0.1:0") as executor:
        port = executor.cluster.scheduler.http_server.port
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=5) as health:
            assert health.status == 200
