"""Every command that writes replaces only regular files.

An output that already exists as a FIFO, a device node or a directory is refused with one
line naming it, and is left exactly as it was: a rename over ``/dev/full`` (as root) would
have destroyed the system's device, and opening a FIFO would block the command forever.
"""

import os
import stat
from pathlib import Path

import pytest

from sipfbm.cli.commands import main


def one_line(code, err):
    return code == 2 and err.startswith("sipfbm: ") and err.count("\n") == 1 and "Traceback" not in err


@pytest.fixture(scope="module")
def excited_log(tmp_path_factory):
    """A 6 s excited run with encoders: a log that ``identify``, ``plot`` and ``animate`` accept."""
    out = tmp_path_factory.mktemp("excited")
    code = main(["simulate", "paper-experiment", "--gains", "lqr", "--excite",
                 "multisine,amplitude=0.15,band=0.5-4,phases=random,seed=1", "--t-final", "6", "--no-figures",
                 "--out", str(out)])
    assert code == 0
    return out / "trajectory.csv"


# (command line with {D} for an output directory, {F} for an output file, {LOG} for a run log; the file that
# the command writes, relative to the working directory)
COMMANDS = {
    "simulate": (["simulate", "--t-final", "0.05", "--no-figures", "--out", "{D}"], "{D}/trajectory.csv"),
    "plot": (["plot", "{LOG}", "--out", "{D}"], "{D}/torques.png"),
    "track": (["track", "hold", "--to-mm", "127", "127", "--t-final", "0.05", "--out", "{D}"], "{D}/summary.json"),
    "workspace": (["workspace", "--resolution", "5", "-o", "{D}"], "{D}/workspace.json"),
    "gains --schedule": (["gains", "--schedule", "--grid", "4", "-o", "{F}"], "{F}"),
    "plan": (["plan", "127,127", "137,127", "--intervals", "10", "-o", "{F}"], "{F}"),
    "animate": (["animate", "{LOG}", "-o", "{F}.html"], "{F}.html"),
    "export mjcf": (["export", "mjcf", "-o", "{F}"], "{F}"),
    "run --log": (["run", "--duration", "0.1", "--log", "{F}"], "{F}"),
    "identify -o": (["identify", "{LOG}", "-o", "{F}"], "{F}"),
    "identify --figure": (["identify", "{LOG}", "--figure", "{F}"], "{F}"),
    "benchmark": (["benchmark", "--runs-per-criterion", "1", "--criteria", "tilt", "--t-final", "0.05",
                   "--no-figure", "-o", "{D}"], "{D}/benchmark.json"),
    "roa": (["roa", "--grid", "3", "--samples", "2", "--t-final", "0.05", "-o", "{D}"], "{D}/roa.json"),
}


def make(kind: str, path: Path) -> None:
    """Put a FIFO, a character device (or, not as root, a link to /dev/null) or a directory at ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        if os.geteuid() == 0:
            os.mknod(path, 0o644 | stat.S_IFCHR, os.makedev(1, 3))  # what /dev/null is
        else:
            os.symlink("/dev/null", path)  # the same stat() as the device it points to
    else:
        path.mkdir()


@pytest.mark.parametrize("kind", ["fifo", "device", "directory"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_output_that_is_not_a_regular_file_is_refused_and_left_alone(capsys, tmp_path, excited_log, command,
                                                                         kind):
    if command == "plan":
        pytest.importorskip("casadi", reason="plan needs the [optimal] extra (CasADi)")
    args, written = COMMANDS[command]
    names = {"D": str(tmp_path / "out"), "F": str(tmp_path / "target"), "LOG": str(excited_log)}
    target = Path(written.format(**names))
    make(kind, target)
    before = os.lstat(target)
    code = main([a.format(**names) for a in args])
    _, err = capsys.readouterr()
    assert one_line(code, err), err
    assert str(target) in err or repr(str(target)) in err, err
    after = os.lstat(target)
    assert (after.st_mode, after.st_ino, after.st_rdev) == (before.st_mode, before.st_ino, before.st_rdev)
    leftovers = [p.name for p in target.parent.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []
