"""The mutual-TLS deployment of ``deploy/tls/``: only nodes with the CA's certificates connect.

``deploy/tls/make-certs.sh`` makes the deployment's CA and certificates in a temporary
directory, and a second, rogue CA with its own certificates in another. The router runs the
``deploy/tls/router.json5`` template rendered for a free loopback port and those files; the
worker runs ``armplan serve --mode client`` with the rendered ``deploy/tls/worker.json5``;
clients use the rendered ``deploy/tls/client.json5``, with the CA's certificate, without one,
with the rogue CA's, or over plain TCP. Every refused node tries to connect once
(``connect/timeout_ms: 0`` with ``connect/exit_on_failure``), so no test waits on a retry.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import pytest
import zenoh
from reliability_support import comparable, encode
from secure_deployment import DEPLOY_DIR, render
from zenoh_fixtures import (
    RunningProcess,
    configured_router_command,
    plan_with_config,
    running,
    serve_command,
)

import planners
from clients import PlanClient, ServiceUnavailableError
from service.planning import PlanExecutor
from service.ports import LOOPBACK, free_port, tcp_endpoint
from service.protocol import PlanResponse

SCRIPT: Final = DEPLOY_DIR / "tls" / "make-certs.sh"
"""The script that makes the deployment's CA and certificates."""
OPENSSL: Final = "/usr/bin/openssl"
WAIT_S: Final = 60.0
"""How long a worker may take to appear [s]."""
SCRIPT_TIMEOUT_S: Final = 60.0
"""How long the certificate script may run [s]."""
TLS: Final = "transport/link/tls"

WORLD = planners.load_world("sphereworld")
REQUEST = {
    "robot": "point",
    "planner": "clfcbf",
    "start": WORLD.starts[0, :2].tolist(),
    "goal": WORLD.goals[0, :2].tolist(),
}


def make_certs(
    directory: Path, *hosts: str, force: bool = False
) -> subprocess.CompletedProcess[str]:
    """Run ``make-certs.sh [--force] directory [hosts...]``."""
    return subprocess.run(
        ["bash", str(SCRIPT), *(["--force"] if force else []), str(directory), *hosts],
        capture_output=True,
        text=True,
        timeout=SCRIPT_TIMEOUT_S,
        check=False,
    )


def openssl(*args: str) -> subprocess.CompletedProcess[str]:
    """Run ``openssl`` with ``args``."""
    return subprocess.run(
        [OPENSSL, *args], capture_output=True, text=True, timeout=SCRIPT_TIMEOUT_S, check=False
    )


def alt_names(certificate: Path) -> str:
    """The subjectAltName extension of ``certificate``, as openssl prints it."""
    return openssl("x509", "-in", str(certificate), "-noout", "-ext", "subjectAltName").stdout


def config_value(path: Path, key: str) -> Any:
    """The value of ``key`` (a zenoh config path) in the config file ``path``."""
    return json.loads(zenoh.Config.from_file(str(path)).get_json(key))


@dataclass(frozen=True)
class TlsDeployment:
    """Certificates and rendered config files of one mutual-TLS router and its nodes.

    Attributes:
        directory: Where the config files are written.
        certs: The deployment's CA and certificates.
        rogue: Another CA, with certificates of the same names signed by it.
        port: The router's loopback port.
    """

    directory: Path
    certs: Path
    rogue: Path
    port: int

    @property
    def endpoint(self) -> str:
        """The router's TLS endpoint."""
        return f"tls/{LOOPBACK}:{self.port}"

    @property
    def router_config(self) -> Path:
        """The router's config file (rendered on first use)."""
        path = self.directory / "router.json5"
        if not path.exists():
            render(
                "tls/router",
                path,
                {
                    "listen/endpoints": [self.endpoint],
                    f"{TLS}/root_ca_certificate": str(self.certs / "ca.pem"),
                    f"{TLS}/listen_certificate": str(self.certs / "router.pem"),
                    f"{TLS}/listen_private_key": str(self.certs / "router.key"),
                },
            )
        return path

    def node_config(
        self,
        template: str = "client",
        signed_by: str = "ca",
        endpoint: str | None = None,
    ) -> Path:
        """The config file of a node of the ``worker`` or ``client`` template.

        The node always checks the router against the deployment's CA.

        Args:
            template: ``worker`` or ``client``.
            signed_by: Whose certificate the node presents: ``ca`` (the deployment's),
                ``rogue`` (the other CA's) or ``none`` (none, mutual TLS off on its side).
            endpoint: Where it connects; the router's TLS endpoint if omitted.
        """
        where = endpoint or self.endpoint
        keys = self.certs if signed_by != "rogue" else self.rogue
        present = signed_by != "none"
        name = f"{template}-{signed_by}-{where.partition('/')[0]}.json5"
        return render(
            f"tls/{template}",
            self.directory / name,
            {
                "connect/endpoints": [where],
                "connect/timeout_ms": 0,
                "connect/exit_on_failure": True,
                f"{TLS}/root_ca_certificate": str(self.certs / "ca.pem"),
                f"{TLS}/connect_certificate": str(keys / f"{template}.pem") if present else None,
                f"{TLS}/connect_private_key": str(keys / f"{template}.key") if present else None,
                f"{TLS}/enable_mtls": present,
            },
        )


@dataclass(frozen=True)
class Running:
    """The running router and worker of the mutual-TLS deployment."""

    deployment: TlsDeployment
    router: RunningProcess
    worker: RunningProcess
    worker_id: str


@pytest.fixture(scope="module")
def deployment(tmp_path_factory: pytest.TempPathFactory) -> TlsDeployment:
    root = tmp_path_factory.mktemp("tls")
    made = TlsDeployment(root, root / "certs", root / "rogue", free_port())
    for directory in (made.certs, made.rogue):
        done = make_certs(directory)
        assert done.returncode == 0, done.stderr
    return made


@pytest.fixture(scope="module")
def tls(deployment: TlsDeployment) -> Iterator[Running]:
    directory = deployment.directory
    router_command = configured_router_command(deployment.router_config, deployment.endpoint)
    worker_config = deployment.node_config("worker")
    serve = serve_command("--mode", "client", "--config", str(worker_config), "--workers", "1")
    with (
        running(router_command, directory / "router.log", deployment.port) as router,
        running(serve, directory / "service.log") as worker,
        PlanClient(config_file=deployment.node_config()) as probe,
    ):
        found = probe.workers(1, timeout=WAIT_S)
        if len(found) != 1:
            raise RuntimeError(f"no worker appeared:\n{worker.log_text()}\n{router.log_text()}")
        yield Running(deployment, router, worker, found[0])


def answered(tls: Running) -> int:
    """Plans the worker has answered so far, as its health reply says."""
    with PlanClient(config_file=tls.deployment.node_config()) as client:
        client.workers(1, timeout=WAIT_S)
        (health,) = client.health()
    assert health.worker == tls.worker_id
    return health.answered


def test_the_script_makes_keys_only_their_owner_reads(deployment: TlsDeployment) -> None:
    for directory in (deployment.certs, deployment.rogue):
        keys = sorted(p.name for p in directory.glob("*.key"))
        assert keys == ["ca.key", "client.key", "router.key", "worker.key"]
        for key in keys:
            assert stat.S_IMODE(os.stat(directory / key).st_mode) == 0o600, key


def test_the_certificates_chain_to_their_own_ca_only(deployment: TlsDeployment) -> None:
    certs, rogue = deployment.certs, deployment.rogue
    for name in ("router", "worker", "client"):
        ok = openssl("verify", "-CAfile", str(certs / "ca.pem"), str(certs / f"{name}.pem"))
        assert ok.returncode == 0, ok.stderr
        mine = openssl("verify", "-CAfile", str(rogue / "ca.pem"), str(rogue / f"{name}.pem"))
        assert mine.returncode == 0, mine.stderr
        other = openssl("verify", "-CAfile", str(certs / "ca.pem"), str(rogue / f"{name}.pem"))
        assert other.returncode != 0
    names = alt_names(certs / "router.pem")
    assert "DNS:localhost" in names and "IP Address:127.0.0.1" in names
    for name in ("worker", "client"):
        subject = openssl("x509", "-in", str(certs / f"{name}.pem"), "-noout", "-subject")
        assert subject.stdout.strip().endswith(f"CN = armplan-{name}")


def test_the_script_names_the_router_s_hosts_and_keeps_an_existing_ca(tmp_path: Path) -> None:
    directory = tmp_path / "certs"
    done = make_certs(directory, "router.example", "10.0.0.5")
    assert done.returncode == 0, done.stderr
    names = alt_names(directory / "router.pem")
    assert "DNS:router.example" in names and "IP Address:10.0.0.5" in names
    assert "localhost" not in names
    ca = (directory / "ca.pem").read_bytes()
    again = make_certs(directory)
    assert again.returncode != 0 and "--force" in again.stderr
    assert (directory / "ca.pem").read_bytes() == ca
    forced = make_certs(directory, force=True)
    assert forced.returncode == 0, forced.stderr
    assert (directory / "ca.pem").read_bytes() != ca


def test_the_router_listens_on_tls_only_and_requires_client_certificates(
    deployment: TlsDeployment,
) -> None:
    for router in (DEPLOY_DIR / "tls" / "router.json5", deployment.router_config):
        endpoints = config_value(router, "listen/endpoints")
        assert endpoints and all(e.startswith("tls/") for e in endpoints), endpoints
        assert config_value(router, TLS)["enable_mtls"] is True
        assert config_value(router, f"{TLS}/root_ca_certificate")
    for template in ("worker", "client"):
        for node in (DEPLOY_DIR / "tls" / f"{template}.json5", deployment.node_config(template)):
            assert all(e.startswith("tls/") for e in config_value(node, "connect/endpoints"))
            link = config_value(node, TLS)
            assert link["enable_mtls"] is True
            assert link["connect_certificate"] and link["connect_private_key"]


def test_the_client_with_the_ca_s_certificate_gets_its_plan(tls: Running) -> None:
    expected = comparable(PlanExecutor("in-process").plan(encode(REQUEST)))
    with PlanClient(config_file=tls.deployment.node_config()) as client:
        assert client.workers(1, timeout=WAIT_S) == [tls.worker_id]
        replies = [client.plan(REQUEST) for _ in range(3)]
    assert all(r.worker == tls.worker_id for r in replies)
    assert all(comparable(r) == expected for r in replies)


def test_the_plan_command_works_with_the_tls_client_config(tls: Running) -> None:
    done = plan_with_config(tls.deployment.node_config(), encode(REQUEST).decode())
    assert done.returncode == 0, done.stderr
    assert PlanResponse.model_validate_json(done.stdout).worker == tls.worker_id


@pytest.mark.parametrize("client", ["no-certificate", "other-ca", "plain-tcp"])
def test_a_client_without_the_ca_s_certificate_cannot_connect(tls: Running, client: str) -> None:
    deployment = tls.deployment
    if client == "no-certificate":
        config = deployment.node_config(signed_by="none")
    elif client == "other-ca":
        config = deployment.node_config(signed_by="rogue")
    else:
        config = deployment.node_config(endpoint=tcp_endpoint(deployment.port))
    before = answered(tls)
    with pytest.raises(ServiceUnavailableError), PlanClient(config_file=config) as refused:
        refused.plan(REQUEST)
    with pytest.raises(zenoh.ZError):
        zenoh.open(zenoh.Config.from_file(str(config)))
    assert answered(tls) == before


def test_a_worker_with_another_ca_s_certificate_cannot_connect(tls: Running) -> None:
    config = tls.deployment.node_config("worker", signed_by="rogue")
    with pytest.raises(zenoh.ZError):
        zenoh.open(zenoh.Config.from_file(str(config)))
    with PlanClient(config_file=tls.deployment.node_config()) as client:
        assert client.workers(1, timeout=WAIT_S) == [tls.worker_id]
