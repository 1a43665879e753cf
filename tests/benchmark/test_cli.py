"""The benchmark and roa commands write their files and print what they found."""

import json

from sipfbm.cli.commands import main


def test_benchmark_writes_json_csv_figure_and_prints_json(capsys, tmp_path):
    out = tmp_path / "b"
    rc = main(["benchmark", "paper", "dlqr", "--criteria", "delay,tilt", "--runs-per-criterion", "12",
               "--t-final", "1", "-o", str(out), "--json"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data["controllers"]) == {"paper", "dlqr"} and data["runs"] == 48
    assert {p.name for p in out.iterdir()} == {"plan.json", "chunks", "benchmark.json", "scores.csv",
                                              "comparison.png"}
    assert json.loads((out / "benchmark.json").read_text()) == {k: v for k, v in data.items() if k != "files"}
    lines = (out / "scores.csv").read_text().splitlines()
    assert lines[0] == "controller,criterion,condition,success_fraction" and len(lines) == 1 + 2 * (6 + 8)
    assert (out / "comparison.png").read_bytes()[:4] == b"\x89PNG"


def test_benchmark_prints_a_table_without_writing_files(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["benchmark", "paper", "--criteria", "lag", "--runs-per-criterion", "6", "--t-final", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "paper" in text and "lag" in text and "overall" in text and list(tmp_path.iterdir()) == []


def test_roa_writes_its_json_and_figure(capsys, tmp_path):
    rc = main(["roa", "lqr", "--grid", "9", "--samples", "100", "--t-final", "1", "-o", str(tmp_path), "--json"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data["slices"]) == {"phi-theta", "phi-dphi", "theta-dtheta", "base"}
    assert (tmp_path / "roa.png").read_bytes()[:4] == b"\x89PNG" and (tmp_path / "roa.json").exists()


def test_roa_of_an_unknown_controller_is_one_line_rc_2(capsys):
    assert main(["roa", "nope"]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err
