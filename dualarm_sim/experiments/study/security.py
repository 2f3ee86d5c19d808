"""Who can run code through a study: TLS on the embedded cluster and on a cluster's scheduler.

Dask sends tasks to its workers and results back to the client as pickles. Whoever can
talk to a scheduler can have its workers run any code as their user; whoever answers as
the scheduler chooses what the study unpickles, and so runs code in the study's process. So:

- the embedded :class:`distributed.LocalCluster` speaks TLS with credentials made for that
  run alone (:func:`local_security`: Dask's ``Security.temporary()``, a fresh self-signed
  key and certificate held in memory by this process and handed to the workers it starts).
  Scheduler, workers and client each present the certificate and accept only peers that
  present it (``ssl.CERT_REQUIRED`` both ways): a process without it is refused at the
  handshake, another local user's included;
- ``--scheduler tls://HOST:PORT`` takes the cluster's CA certificate, this client's
  certificate and key (``--tls-ca-file``, ``--tls-cert``, ``--tls-key``, the options
  ``dask scheduler`` and ``dask worker`` take) or Dask's own configuration
  (``distributed.comm.tls.ca-file``, ``.client.cert``, ``.client.key``);
- ``--scheduler tcp://HOST:PORT``, plain, is accepted on a loopback address only (the
  user's own machine, where every local user can reach it too), and elsewhere only with
  ``--insecure``, which says what it allows (:func:`scheduler_security`).
"""

from __future__ import annotations

import ipaddress
from pathlib import Path

from dualarm_sim.errors import DualarmError

#: The one-line answer to a plain scheduler off this host, and what ``--insecure`` prints.
PLAIN_RISK = ("anyone who can reach that scheduler can run code as its workers' user, anyone who can "
              "answer in its place can run code here (the study unpickles its results), and the network "
              "sees every task and result")


class SecurityError(DualarmError):
    """A cluster's connection would let others run code through the study, or its TLS
    settings are incomplete or unreadable."""


def local_security():
    """TLS credentials for one run of the embedded cluster (:class:`distributed.Security`)."""
    from distributed.security import Security

    try:
        return Security.temporary()
    except ImportError as err:
        raise SecurityError(f"the local cluster's TLS credentials need the cryptography package ({err}): "
                            f"allowed an install with the study extra, pip install -e '.[study]'") from None


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine's loopback interface (no name is resolved).

    >>> [is_loopback(h) for h in ("127.0.0.1", "127.3.0.1", "::1", "localhost", "10.0.0.5", "", "db")]
    [True, True, True, True, False, False, False]
    """
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def scheduler_security(address: str, ca_file=None, cert=None, key=None, insecure: bool = False):
    """The :class:`distributed.Security` to reach ``address`` with, and the line to print
    (None when there is nothing to say).

    Raises
    ------
    SecurityError
        One line: a scheme other than ``tls://`` and ``tcp://``; a plain ``tcp://`` scheduler
        off this host without ``insecure``; TLS files with a ``tcp://`` address; a ``tls://``
        address without credentials; a TLS file missing or unreadable.
    """
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.security import Security

    what = f"--scheduler {address}"
    try:
        scheme, loc = parse_address(address)
        host = parse_host_port(loc)[0] if scheme in ("tcp", "tls") else ""
    except ValueError as err:
        raise SecurityError(f"{what}: {err}; allowed tls://HOST:PORT, or tcp://HOST:PORT") from None
    files = {"tls_ca_file": ca_file, "tls_client_cert": cert, "tls_client_key": key}
    given = {k: str(v) for k, v in files.items() if v is not None}
    if scheme == "tcp":
        if given:
            raise SecurityError(f"{what}: --tls-ca-file, --tls-cert and --tls-key are for a TLS scheduler: "
                                f"allowed its address as tls://{loc}")
        if is_loopback(host):
            return Security(require_encryption=False), None
        if not insecure:
            raise SecurityError(f"{what}: plain TCP off this host: {PLAIN_RISK}; allowed tls://{loc} with "
                                f"--tls-ca-file, --tls-cert and --tls-key, a loopback address, or --insecure")
        return Security(require_encryption=False), f"--insecure: {address} without TLS: {PLAIN_RISK}"
    if scheme != "tls":
        raise SecurityError(f"{what}: the scheme {scheme}:// is not allowed: tls://HOST:PORT, or tcp://HOST:PORT")
    for option, path in zip(("--tls-ca-file", "--tls-cert", "--tls-key"), files.values()):
        if path is not None and not Path(path).is_file():
            raise SecurityError(f"{what}: {option} {path}: no such file")
    sec = Security(require_encryption=True, **given)  # what is not given comes from Dask's configuration
    if not (sec.tls_ca_file and sec.tls_client_cert):
        raise SecurityError(f"{what}: no TLS credentials: allowed --tls-ca-file and --tls-cert (and --tls-key "
                            f"unless the key is in the certificate's file), or distributed.comm.tls.ca-file "
                            f"and distributed.comm.tls.client.cert in Dask's configuration")
    try:
        sec.get_connection_args("client")  # reads the files: a bad one is named now, not mid-connect
    except (OSError, ValueError) as err:  # ssl.SSLError is an OSError
        raise SecurityError(f"{what}: the TLS files cannot be used ({type(err).__name__}: "
                            f"{' '.join(str(err).split())[:200]}); allowed PEM files of the cluster's CA "
                            f"and a certificate and key it signed") from None
    return sec, None
