"""``sipfbm benchmark`` (and ``roa``) on damaged inputs: one line and rc 2 (a damaged chunk: recomputed and
named in one line, rc 0), never a traceback or a hang.

Four classes, from a hostile run: a ``--plan`` file that is a device, a FIFO, a directory, cut
short, not an ``.npz`` or nested too deep; chunk files of a ``--resume`` directory that are
damaged (recomputed and named, one line each, and the scores are those of an intact run) and a
``plan.json`` that is not a plan (refused by name); ``--scheduler`` addresses of other forms,
and ports where something that is not a Dask scheduler listens (silent, or answering junk);
and a ``--scheduler`` run leaves no Dask scratch files on the client's side.

Every CLI call is a subprocess with a generous timeout (a hang fails the test instead of the
suite) and a 2 GiB data limit (a read of ``/dev/zero`` fails the test instead of the machine).
"""

import json
import os
import pty
import re
import shutil
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from sipfbm.benchmark import Plan
from sipfbm.benchmark.plan import Chunk
from sipfbm.benchmark.store import ChunkStore, ResumeError, chunk_digest, plan_id
from sipfbm.core.errors import SettingsError

ROOT = str(Path(__file__).resolve().parents[2])
#: A tiny benchmark: one controller, one criterion, four runs (one chunk); one run of four balances.
TINY = ["--runs-per-criterion", "4", "--criteria", "tilt", "--t-final", "0.3", "--no-figure"]
CHUNK = Path("chunks") / "c0-k0-0000000.npz"
#: A hang is a test failure after this long, s (a refusal takes well under a second; connecting, 5 s).
HANG_S = 120


#: Runs ``sipfbm`` with at most 2 GiB of data (set by the child itself: a ``preexec_fn`` is unsafe beside threads).
_LIMITED = ("import resource, runpy; resource.setrlimit(resource.RLIMIT_DATA, (2 << 30, 2 << 30)); "
            "runpy.run_module('sipfbm.cli', run_name='__main__', alter_sys=True)")


def sipfbm(*args: str, env: dict | None = None, stderr=subprocess.PIPE) -> subprocess.CompletedProcess:
    """``sipfbm ARGS`` in a subprocess: at most :data:`HANG_S` s and 2 GiB of data (``env``: None removes)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [ROOT, os.environ.get("PYTHONPATH")])),
           **(env or {})}
    return subprocess.run([sys.executable, "-c", _LIMITED, *args], stdout=subprocess.PIPE, stderr=stderr,
                          text=True, timeout=HANG_S, env={k: v for k, v in env.items() if v is not None})


def one_line(proc: subprocess.CompletedProcess) -> str:
    """The one line on stderr of a refused command (rc 2, no traceback)."""
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("sipfbm: "), proc.stderr[-2000:]
    return lines[0]


# ---------------------------------------------------------------- 1. the --plan file

def _plan_arrays(meta: str) -> dict:
    n = 4
    return {"t": np.linspace(0.0, 1.0, n + 1), "z": np.zeros((n + 1, 8)), "tau": np.zeros((n, 2)),
            "params": np.ones(18), "meta": np.array(meta)}


def _plan_file(tmp_path: Path, kind: str) -> str:
    path = tmp_path / "plan.npz"
    if kind == "device":
        return "/dev/zero"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path = tmp_path / "plan.d"
        path.mkdir()
    elif kind in ("truncated", "empty", "text"):
        np.savez(path, **_plan_arrays('{"format": "sipfbm-plan-1"}'))
        raw = path.read_bytes()
        path.write_bytes({"truncated": raw[: len(raw) // 2], "empty": b"", "text": b"not a plan\n"}[kind])
    elif kind == "nested":
        np.savez(path, **_plan_arrays('{"format": "sipfbm-plan-1", "status": ' + "[" * 100_000 + "]" * 100_000 + "}"))
    elif kind == "bomb":  # 64 kB on disk, 64 MiB unpacked (a plan file holds at most 16 MiB)
        np.savez_compressed(path, **{**_plan_arrays("{}"), "t": np.zeros(1 << 23)})
    elif kind == "objects":
        np.savez(path, **{**_plan_arrays("{}"), "t": np.array([{"a": 1}], dtype=object)}, allow_pickle=True)
    return str(path)


@pytest.mark.parametrize("kind, words", [
    ("device", "it is a character device"),
    ("fifo", "it is a FIFO"),
    ("directory", "is a directory"),
    ("truncated", "not an .npz file"),
    ("empty", "not an .npz file"),
    ("text", "not an .npz file"),
    ("nested", "nested too deeply"),
    ("bomb", "unpack to"),
    ("objects", "Object arrays cannot be loaded"),
])
def test_a_damaged_plan_file_is_refused_by_name(tmp_path, kind, words):
    path = _plan_file(tmp_path, kind)
    line = one_line(sipfbm("benchmark", *TINY, "--plan", path))
    assert words in line and os.path.basename(path) in line, line


# ---------------------------------------------------------------- 2. a --resume directory

@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished tiny benchmark: its directory and its scores."""
    out = tmp_path_factory.mktemp("bench") / "b"
    proc = sipfbm("benchmark", "lqr", *TINY, "-o", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)["controllers"]


def _records(path: Path) -> dict:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _rewrite(path: Path, *, forge: bool = False, **changes) -> None:
    """The chunk file with records changed (None: removed); ``forge``: with a checksum made to match."""
    rec = {k: v for k, v in {**_records(path), **changes}.items() if v is not None}
    if forge:
        plan = Plan.from_dict(json.loads((path.parent.parent / "plan.json").read_text()))
        rec.pop("sha256", None)
        rec["sha256"] = np.array(chunk_digest(plan_id(plan), "c0-k0-0000000", rec))
    np.savez(path, **rec)


def _replace(path: Path, kind: str) -> None:
    path.unlink()
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    else:
        path.symlink_to("/dev/zero")


def _damage(path: Path, kind: str) -> None:
    raw = path.read_bytes()
    cut = {"empty": b"", "truncated": raw[:-30], "half": raw[: len(raw) // 2]}
    if kind in cut:
        path.write_bytes(cut[kind])
    elif kind in ("fifo", "directory", "device"):
        _replace(path, kind)
    elif kind == "strings":
        _rewrite(path, code=np.array(["0"] * 4))
    elif kind == "nan":
        _rewrite(path, peak_tau=np.full(4, np.nan))
    elif kind == "forged-nan":  # a matching checksum: the records' own checks catch it
        _rewrite(path, forge=True, peak_tau=np.full(4, np.nan))
    elif kind == "forged-code":
        _rewrite(path, forge=True, code=np.array([0, 0, 0, 99]))
    elif kind == "no-checksum":
        _rewrite(path, sha256=None)


@pytest.mark.parametrize("kind, words", [
    ("empty", "not an .npz file"),
    ("truncated", "not an .npz file"),
    ("half", "not an .npz file"),
    ("directory", "it is a directory"),
    ("fifo", "it is a FIFO"),
    ("device", "it is a character device"),
    ("strings", "does not match its checksum"),
    ("nan", "does not match its checksum"),
    ("forged-nan", "record 'peak_tau' of run 0 is impossible: nan"),
    ("forged-code", "record 'code' of run 3 is impossible: 99"),
    ("no-checksum", "carries no checksum"),
])
def test_a_damaged_chunk_is_recomputed_and_named(finished, tmp_path, kind, words):
    out, scores = finished
    resumed = tmp_path / "b"
    shutil.copytree(out, resumed, symlinks=True)
    _damage(resumed / CHUNK, kind)
    proc = sipfbm("benchmark", "lqr", *TINY, "--resume", str(resumed), "--json")
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 0 and len(lines) == 1, proc.stderr[-2000:]
    assert lines[0].startswith("sipfbm: chunk 1 of lqr/tilt (runs 0-3) is damaged") and words in lines[0], lines[0]
    assert "recomputing it" in lines[0]
    assert json.loads(proc.stdout)["controllers"] == scores  # the scores of the intact benchmark
    if kind in ("fifo", "directory", "device"):  # left as it was, and said
        assert "not stored" in lines[0] and not (resumed / CHUNK).is_file()
    else:  # replaced by the recomputed chunk, which reads back
        again = sipfbm("benchmark", "lqr", *TINY, "--resume", str(resumed))
        assert again.returncode == 0 and again.stderr.strip() == "", again.stderr


#: Records every rule allows (run 0 completed its 300 samples, the others fell after 10), to damage one at a time.
SOUND = {"code": np.array([0, 10, 10, 10]), "done": np.array([300, 10, 10, 10]), "peak_tilt": np.full(4, 0.1),
         "peak_tau": np.full(4, 0.1), "last_out": np.full(4, -1), "goal_distance": np.full(4, np.nan)}


def _store(tmp_path: Path) -> tuple[Plan, Path]:
    """A tiny plan and its one chunk file, written by the store with :data:`SOUND` records."""
    plan = Plan(controllers=("lqr",), criteria=("tilt",), runs_per_criterion=4, t_final=0.3)
    ChunkStore(tmp_path, plan, resume=False).save(Chunk(0, 0, 0, 4), SOUND)
    return plan, tmp_path / CHUNK


def test_sound_records_read_back(tmp_path):
    plan, _ = _store(tmp_path)
    store = ChunkStore(tmp_path, plan, resume=True)
    assert store.damaged == [] and store.load(Chunk(0, 0, 0, 4))["done"].tolist() == [300, 10, 10, 10]


@pytest.mark.parametrize("changes, words", [
    ({"code": np.array([0, 10, 10, 7])}, "record 'code' of run 3 is impossible: 7"),
    ({"code": np.zeros(4)}, "record 'code' is float64"),
    ({"done": np.array([299, 10, 10, 10])}, "record 'done' of run 0"),  # completed, yet a sample short
    ({"done": np.array([300, 10, 10, 301])}, "record 'done' of run 3"),
    ({"done": np.array([300, -1, 10, 10])}, "record 'done' of run 1"),
    ({"last_out": np.array([-2, -1, -1, -1])}, "record 'last_out' of run 0"),
    ({"last_out": np.array([-1, 11, -1, -1])}, "record 'last_out' of run 1"),
    ({"peak_tilt": np.array([0.1, np.inf, 0.1, 0.1])}, "record 'peak_tilt' of run 1"),
    ({"peak_tilt": np.array([0.5, 0.1, 0.1, 0.1])}, "record 'peak_tilt' of run 0"),  # completed past the limit
    ({"peak_tau": np.array([0.1, 0.1, -0.1, 0.1])}, "record 'peak_tau' of run 2"),
    ({"peak_tau": np.array([np.nan, 0.1, 0.1, 0.1])}, "record 'peak_tau' of run 0"),
    ({"goal_distance": np.zeros(4)}, "record 'goal_distance' of run 0"),  # no move: NaN only
    ({"peak_tau": np.zeros(3)}, "of shape (3,)"),
    ({"done": None}, "records done missing"),
    ({"extra": np.zeros(4)}, "extra unknown"),
    ({"summary": np.array("[1, 2]")}, "not of an object"),
    ({"summary": np.array("{" * 5000)}, "record 'summary' is not JSON"),
    ({"summary": np.array("[" * 100_000 + "]" * 100_000)}, "record 'summary' is nested too deeply"),
])
def test_impossible_records_are_damage_even_with_a_matching_checksum(tmp_path, changes, words):
    plan, path = _store(tmp_path)
    _rewrite(path, forge=True, **changes)
    store = ChunkStore(tmp_path, plan, resume=True)
    assert store.load(Chunk(0, 0, 0, 4)) is None
    assert len(store.damaged) == 1 and words in store.damaged[0], store.damaged


def test_a_chunk_file_of_another_chunk_or_benchmark_does_not_pass(tmp_path):
    plan, path = _store(tmp_path / "a")
    other = Plan(controllers=("lqr",), criteria=("tilt",), runs_per_criterion=4, t_final=0.3, seed=1)
    ChunkStore(tmp_path / "b", other, resume=False)
    shutil.copy(path, tmp_path / "b" / CHUNK)  # same records, same key, another plan
    store = ChunkStore(tmp_path / "b", other, resume=True)
    assert "does not match its checksum" in store.damaged[0]
    assert ChunkStore(tmp_path / "a", plan, resume=True).damaged == []


def _break_plan_json(path: Path, kind: str) -> None:
    text = path.read_text()
    contents = {"empty": "", "truncated": text[: len(text) // 2], "not-json": "hello", "binary": None,
                "nested": "[" * 100_000 + "]" * 100_000, "nested-object": '{"a": ' * 990 + "1" + "}" * 990,
                "list": "[1, 2]"}
    if kind == "binary":
        path.write_bytes(bytes(range(256)))
    elif kind in contents:
        path.write_text(contents[kind])
    else:
        _replace(path, kind)


@pytest.mark.parametrize("kind, words", [
    ("empty", "is not a benchmark plan"),
    ("truncated", "is not a benchmark plan"),
    ("not-json", "is not a benchmark plan"),
    ("binary", "not UTF-8 text"),
    ("nested", "nested too deeply"),
    ("nested-object", "nested too deeply"),
    ("list", "JSON of a list"),
    ("fifo", "it is a FIFO"),
    ("device", "it is a character device"),
    ("directory", "it is a directory"),
])
def test_a_damaged_plan_json_is_refused_by_name_untouched(finished, tmp_path, kind, words):
    out, _ = finished
    resumed = tmp_path / "b"
    shutil.copytree(out, resumed, symlinks=True)
    _break_plan_json(resumed / "plan.json", kind)
    before = sorted((p.name, p.stat().st_size if p.is_file() else -1) for p in (resumed / "chunks").iterdir())
    line = one_line(sipfbm("benchmark", "lqr", *TINY, "--resume", str(resumed)))
    assert words in line and "plan.json" in line, line
    assert sorted((p.name, p.stat().st_size if p.is_file() else -1) for p in (resumed / "chunks").iterdir()) == before


def test_the_store_refuses_a_damaged_plan_json_in_the_library_too(tmp_path):
    plan = Plan(controllers=("lqr",), criteria=("tilt",), runs_per_criterion=4, t_final=0.3)
    ChunkStore(tmp_path, plan, resume=False)
    (tmp_path / "plan.json").write_text("[" * 100_000)
    with pytest.raises(ResumeError, match="plan.json' is not a benchmark plan"):
        ChunkStore(tmp_path, plan, resume=True)


# ---------------------------------------------------------------- 3. --scheduler

ROA = ["--grid", "3", "--samples", "4", "--t-final", "0.05"]


@pytest.mark.parametrize("command", ["benchmark", "roa"])
@pytest.mark.parametrize("address", ["tcp://127.0.0.1:99999", "tcp://127.0.0.1:0", "http://127.0.0.1:1",
                                     "tcp://[::1", "tcp://[nope]:1", "inproc://x", "ucx://127.0.0.1:1",
                                     "ws://127.0.0.1:1", "tcp://127.0.0.1", "tcp://:1", "127.0.0.1:8786",
                                     "tcp://127.0.0.1:8786/x", "tcp://127.0.0.1:1\nsecond line"])
def test_a_scheduler_address_of_another_form_is_one_line(capsys, command, address):
    from sipfbm.cli.commands import main

    assert main([command, *(TINY if command == "benchmark" else ROA), "--scheduler", address]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "bad Dask scheduler address" in lines[0], lines
    assert "tcp://HOST:PORT or tls://HOST:PORT" in lines[0], lines


@pytest.mark.parametrize("command", ["benchmark", "roa"])
def test_a_bad_address_leaves_nothing_else_on_stderr(command):
    line = one_line(sipfbm(command, *(TINY if command == "benchmark" else ROA), "--scheduler", "http://127.0.0.1:1"))
    assert "bad Dask scheduler address 'http://127.0.0.1:1'" in line


def test_the_library_refuses_a_bad_address_and_timeout():
    from sipfbm.benchmark.engine import DaskExecutor, check_scheduler_address

    assert check_scheduler_address("tls://[::1]:8786") == "tls://[::1]:8786"
    assert check_scheduler_address("tcp://sched-1.example.org:65535") == "tcp://sched-1.example.org:65535"
    for bad in ("tcp://127.0.0.1:65536", 8786, b"tcp://127.0.0.1:1", "tcp://[::g]:1"):
        with pytest.raises(SettingsError, match="bad Dask scheduler address"):
            DaskExecutor(bad)
    for timeout in (0, -1, float("nan"), float("inf")):
        with pytest.raises(SettingsError, match="timeout"):
            DaskExecutor("tcp://127.0.0.1:8786", timeout=timeout)


class Listener:
    """A TCP server on 127.0.0.1 that is not a Dask scheduler: it accepts, then says nothing or sends junk."""

    def __init__(self, junk: bytes | None):
        self.junk, self.conns = junk, []
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)  # kept open: a silent peer
            if self.junk is not None:
                try:
                    conn.sendall(self.junk)
                except OSError:
                    pass

    def close(self):
        self.sock.close()
        for conn in self.conns:
            conn.close()


#: What a foreign listener sends: nothing, an HTTP answer, random bytes, a frame header promising 1 GiB.
FOREIGN = {"silent": None, "http": b"HTTP/1.0 200 OK\r\nContent-Length: 0\r\n\r\n",
           "random": bytes(np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8)),
           "big-frame": (1).to_bytes(8, "little") + (1 << 30).to_bytes(8, "little")}


@pytest.fixture(params=sorted(FOREIGN))
def foreign(request):
    listener = Listener(FOREIGN[request.param])
    yield listener
    listener.close()


def test_a_foreign_listener_is_refused_within_the_timeout(foreign):
    pytest.importorskip("distributed")
    from sipfbm.benchmark.engine import DaskExecutor

    outcome = {}

    def enter():
        try:
            with DaskExecutor(foreign.address, timeout=1.0):
                outcome["entered"] = True
        except Exception as exc:
            outcome["error"] = exc

    thread = threading.Thread(target=enter, daemon=True)
    thread.start()
    thread.join(HANG_S)  # generous: the bound is the injected 1 s timeout
    assert not thread.is_alive(), "connecting to a foreign listener hung"
    assert isinstance(outcome.get("error"), SettingsError), outcome
    assert foreign.address in str(outcome["error"]) and "\n" not in str(outcome["error"])


@pytest.mark.parametrize("command, junk", [("benchmark", None), ("roa", FOREIGN["random"])])
def test_the_cli_on_a_foreign_listener_is_one_line(command, junk):
    pytest.importorskip("distributed")
    listener = Listener(junk)
    try:
        line = one_line(sipfbm(command, *(TINY if command == "benchmark" else ROA), "--scheduler", listener.address))
    finally:
        listener.close()
    assert listener.address in line and ("did not answer" in line or "not a Dask scheduler" in line), line


def test_a_failed_connection_is_one_line_on_a_terminal_too():
    """The progress bar is drawn on a terminal: the connection is made before it, so a failure is one line."""
    pytest.importorskip("distributed")
    listener = Listener(FOREIGN["random"])
    master, slave = pty.openpty()
    chunks = []

    def drain():  # concurrently: a long traceback must not block the child on a full terminal buffer
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child's end is closed and everything was read
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        proc = sipfbm("benchmark", *TINY, "--scheduler", listener.address, stderr=slave)
    finally:
        os.close(slave)
        listener.close()
    reader.join(HANG_S)
    os.close(master)
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", b"".join(chunks).decode(errors="replace"))
    lines = [line for line in re.split(r"[\r\n]+", text) if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and listener.address in lines[0], lines


# ---------------------------------------------------------------- 4. no scratch files on the client's side

@pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")  # its HTTP server moves elsewhere
def test_a_scheduler_run_leaves_no_dask_scratch_files_on_the_client(tmp_path):
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    client_tmp = tmp_path / "client-tmp"
    client_tmp.mkdir()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, host="127.0.0.1", protocol="tcp://",
                      dashboard_address=None, scheduler_port=0, local_directory=str(tmp_path / "cluster")) as cluster:
        proc = sipfbm("benchmark", "lqr", *TINY, "--scheduler", cluster.scheduler_address,
                      env={"TMPDIR": str(client_tmp), "DASK_TEMPORARY_DIRECTORY": None})
    assert proc.returncode == 0 and proc.stderr.strip() == "", proc.stderr[-2000:]
    assert list(client_tmp.iterdir()) == []  # no dask-scratch-space, no lock files
