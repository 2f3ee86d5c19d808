"""Who can run code through a study (``dualarm_sim/experiments/study/security.py``).

The embedded cluster speaks TLS with credentials made for the run: a client that connects to
its running scheduler, workers or nannies without them (plain TCP, TLS without a certificate,
TLS with another run's certificate) is refused at the handshake, while the same raw client with
the run's own certificate is answered (so the refusals are the credentials', not the socket's);
Dask's HTTP servers, which take no credentials, answer the health check and nothing else.
``--scheduler`` refuses plain TCP off this host unless ``--insecure``, which says what it allows,
and a ``tls://`` scheduler without credentials; each is one line and exit 2 before anything
starts. The TLS cluster given by address and credential files is the cluster test of
``tests/test_study.py``.
"""

from __future__ import annotations

import socket
import ssl

import pytest

distributed = pytest.importorskip("distributed")
try:  # the study extra installs it beside distributed: its absence is breakage, not a skip
    import cryptography  # noqa: F401
except ImportError:
    pytest.fail("distributed is installed without cryptography: the study extra lists both", pytrace=False)

from dualarm_sim.experiments.study import engine  # noqa: E402
from dualarm_sim.experiments.study.cli import main  # noqa: E402
from dualarm_sim.experiments.study.security import PLAIN_RISK, SecurityError, scheduler_security  # noqa: E402

SPEC = "scenario: paper\nduration: 0.05\nsamples: 1\nvary:\n  object.mass: {grid: [2.0]}\n"


def write_pems(tmp_path, security, name: str):
    """The in-memory certificate and key of a ``Security.temporary()`` as files."""
    cert, key = tmp_path / f"{name}.pem", tmp_path / f"{name}.key"
    cert.write_text(security.tls_client_cert)
    key.write_text(security.tls_client_key)
    return cert, key


def _answer(host: str, port: int, tls: ssl.SSLContext | None) -> bytes | str:
    """What a server says to a raw client: the first bytes it sends (Dask's handshake), or
    why there are none."""
    try:
        with socket.create_connection((host, port), timeout=20) as raw:
            sock = tls.wrap_socket(raw) if tls else raw
            if not tls:
                sock.sendall(b"\x00" * 64)  # a plain client's first message
            return sock.recv(64) or "closed"
    except (ssl.SSLError, ConnectionResetError, BrokenPipeError) as err:
        return type(err).__name__


def _context(cert=None, key=None) -> ssl.SSLContext:
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE  # the server's refusal is what is tested
    if cert:
        ctx.load_cert_chain(cert, key)
    return ctx


def test_the_embedded_cluster_refuses_every_client_without_the_runs_credentials(tmp_path):
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.security import Security

    with engine.connect(workers=1) as client:
        info = client.scheduler_info()
        addresses = [client.scheduler.address, *info["workers"], *(w["nanny"] for w in info["workers"].values())]
        assert len(addresses) == 3 and all(a.startswith("tls://127.0.0.1:") for a in addresses), addresses
        own = write_pems(tmp_path, client.security, "own")
        other = write_pems(tmp_path, Security.temporary(), "other")
        for address in addresses:
            host, port = parse_host_port(parse_address(address)[1])
            assert isinstance(_answer(host, port, _context(*own)), bytes), f"{address}: the run's own client"
            assert _answer(host, port, None) in ("closed", "ConnectionResetError", "SSLError"), address
            assert _answer(host, port, _context()) in ("closed", "ConnectionResetError", "SSLError"), address
            assert _answer(host, port, _context(*other)) in ("closed", "ConnectionResetError", "SSLError"), address
        # Dask's own client without them: refused before a byte is sent
        with pytest.raises(TypeError, match="TLS expects a `ssl_context`"):
            distributed.Client(client.scheduler.address, timeout="5s", set_as_default=False)
        # Dask's HTTP servers (plain, on loopback): the health check and nothing else to read
        http = _listening_ports() - {parse_host_port(parse_address(a)[1])[1] for a in addresses}
        assert len(http) == 2, http  # the scheduler's and the worker's
        for port in http:
            assert _http(port, "/health") == 200, port
            for path in ("/info/main/workers.html", "/metrics", "/json/counts.json", "/statics/"):
                assert _http(port, path) == 404, (port, path)
        assert client.submit(sum, [1, 2], pure=False).result() == 3  # and the study's client still works


def _listening_ports() -> set[int]:
    """The TCP ports this process and its children listen on."""
    import psutil  # a dependency of distributed

    me = psutil.Process()
    return {c.laddr.port for p in (me, *me.children(recursive=True))
            for c in p.net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN}


def _http(port: int, path: str) -> int:
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=20) as r:
            return r.status
    except urllib.error.HTTPError as err:
        return err.code


@pytest.mark.parametrize("address, insecure, note", [
    ("tcp://127.0.0.1:8786", False, None), ("tcp://[::1]:8786", False, None), ("localhost:8786", False, None),
    ("tcp://10.0.0.5:8786", True, f"--insecure: tcp://10.0.0.5:8786 without TLS: {PLAIN_RISK}"),
])
def test_plain_tcp_is_taken_on_loopback_and_elsewhere_only_with_insecure(address, insecure, note):
    sec, said = scheduler_security(address, insecure=insecure)
    assert said == note and sec.require_encryption is False


@pytest.mark.parametrize("args, line", [
    (["--scheduler", "tcp://10.0.0.5:8786"], "--scheduler tcp://10.0.0.5:8786: plain TCP off this host: anyone "
     "who can reach that scheduler can run code as its workers' user"),
    (["--scheduler", "tcp://10.0.0.5:8786", "--tls-cert", "c.pem"], "are for a TLS scheduler: allowed its "
     "address as tls://10.0.0.5:8786"),
    (["--scheduler", "tls://127.0.0.1:8786"], "--scheduler tls://127.0.0.1:8786: no TLS credentials: allowed "
     "--tls-ca-file and --tls-cert"),
    (["--scheduler", "tls://127.0.0.1:8786", "--tls-ca-file", "nope.pem", "--tls-cert", "c.pem"],
     "--tls-ca-file nope.pem: no such file"),
    (["--scheduler", "tls://127.0.0.1:8786", "--tls-ca-file", "spec.yaml", "--tls-cert", "spec.yaml"],
     "the TLS files cannot be used (SSLError"),
    (["--scheduler", "ucx://127.0.0.1:8786"], "the scheme ucx:// is not allowed: tls://HOST:PORT, or tcp://HOST:PORT"),
    (["--tls-cert", "c.pem"], "--tls-ca-file, --tls-cert and --tls-key are for a --scheduler"),
])
def test_a_scheduler_that_would_let_others_run_code_is_one_line_before_anything_starts(
        tmp_path, monkeypatch, capsys, args, line):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "spec.yaml").write_text(SPEC)
    (tmp_path / "c.pem").write_text("not a certificate\n")
    try:
        code = main(["spec.yaml", "-o", "o", *args])
    except SystemExit as stop:  # argparse's usage error
        code = stop.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and line in err[-1], err
    assert len(err) == 1 or err[0].startswith("usage:"), err
    assert not (tmp_path / "o").exists(), "nothing started"


def test_insecure_prints_what_it_allows_then_tries_the_plain_scheduler(tmp_path, capsys):
    """0.0.0.0 is not loopback (nothing leaves this host: a connect to it is a local one)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    (tmp_path / "spec.yaml").write_text(SPEC)
    code = main([str(tmp_path / "spec.yaml"), "-o", str(tmp_path / "o"), "--scheduler", f"tcp://0.0.0.0:{port}",
                 "--insecure", "--connect-timeout", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[0] == f"study: --insecure: tcp://0.0.0.0:{port} without TLS: {PLAIN_RISK}", err
    assert err[1].startswith(f"study: --scheduler tcp://0.0.0.0:{port}: cannot connect within 1 s"), err


def test_the_library_refuses_a_plain_remote_scheduler_too():
    with pytest.raises(SecurityError, match="plain TCP off this host"):
        with engine.connect("tcp://10.0.0.5:8786"):
            pass
