"""The local Dask cluster of ``--dask-local`` admits only its own client.

Any local user can connect to a port on 127.0.0.1; a Dask scheduler that accepted them would
run their code as the user who started the benchmark. The cluster speaks TLS with credentials
made for it alone, so a client without them (plain TCP, or TLS with other credentials) is
refused and runs nothing. The foreign client runs as uid 65534 where the test can switch to
it and that user can run this interpreter; otherwise as the same user, which has no more
than another user would: the credentials live only in this process's memory.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("distributed", reason="the Dask engine needs the [distributed] extra")
pytest.importorskip("cryptography", reason="the local cluster's TLS credentials need the [distributed] extra")

from distributed import Security  # noqa: E402

from sipfbm.benchmark.engine import DaskExecutor  # noqa: E402

#: A foreign client: connect without this cluster's credentials and try to run code there.
FOREIGN = textwrap.dedent("""
    import os, sys
    from distributed import Client, Security
    address, how = sys.argv[1], sys.argv[2]
    try:
        if how == "tcp":
            client = Client(address.replace("tls://", "tcp://"), timeout=3)
        else:
            client = Client(address, security=Security.temporary(), timeout=3)
    except Exception as exc:
        print("refused", type(exc).__name__)
        sys.exit(0)
    print("ran as uid", client.submit(os.getuid).result(timeout=10))
""")


def as_nobody() -> dict:
    """Popen arguments that run the child as uid 65534, if this test may switch and that user can run Python."""
    if os.geteuid() != 0:
        return {}
    kwargs = {"preexec_fn": lambda: (os.setgid(65534), os.setuid(65534)), "cwd": "/",
              "env": {**os.environ, "HOME": "/tmp", "DASK_TEMPORARY_DIRECTORY": "/tmp"}}
    try:
        subprocess.run([sys.executable, "-c", "import distributed"], check=True, capture_output=True, timeout=120,
                       **kwargs)
    except (OSError, subprocess.CalledProcessError):
        return {}  # the interpreter lies where nobody cannot read it: the same user without credentials then
    return kwargs


def foreign_client(address: str, how: str) -> str:
    proc = subprocess.run([sys.executable, "-c", FOREIGN, address, how], capture_output=True, text=True,
                          timeout=120, **as_nobody())
    return proc.stdout.strip() or proc.stderr.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def cluster():
    with DaskExecutor(local_workers=1, timeout=60) as ex:
        yield ex


def test_the_local_cluster_listens_on_loopback_with_tls_only(cluster):
    assert cluster.address.startswith("tls://127.0.0.1:")
    workers = cluster._client.scheduler_info()["workers"]
    assert workers and all(w.startswith("tls://127.0.0.1:") for w in workers)
    # no dashboard, and the HTTP server every scheduler opens beside its port shows nothing
    import urllib.error
    import urllib.request

    port = cluster._cluster.scheduler.http_server.port if hasattr(cluster._cluster.scheduler.http_server, "port") \
        else cluster._client.scheduler_info()["services"]["dashboard"]
    for page in ("/status", "/info/main/workers.html", "/json/index.html", "/metrics", "/health"):
        with pytest.raises(urllib.error.HTTPError) as answer:
            urllib.request.urlopen(f"http://127.0.0.1:{port}{page}", timeout=10)
        assert answer.value.code == 404, page


@pytest.mark.parametrize("how", ["tcp", "tls with other credentials"])
def test_a_foreign_client_is_refused_and_runs_nothing(cluster, how):
    answer = foreign_client(cluster.address, "tcp" if how == "tcp" else "tls")
    assert answer.startswith("refused"), answer


def test_its_own_client_runs_tasks(cluster):
    assert list(cluster.run(pow, [(2, 10)])) == [((2, 10), 1024)]


def test_its_scratch_space_is_private_and_removed():
    with DaskExecutor(local_workers=1, timeout=60) as ex:
        scratch = Path(ex._scratch)
        assert scratch.is_dir() and (scratch.stat().st_mode & 0o077) == 0
        assert list(ex.run(pow, [(3, 2)])) == [((3, 2), 9)]
    assert not scratch.exists()


def test_temporary_credentials_differ_per_cluster():
    # the property the refusal above rests on: no two clusters (or a guessing client) share a certificate
    assert Security.temporary().tls_ca_file != Security.temporary().tls_ca_file
