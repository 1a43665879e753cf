"""The lab's first two steps, chained as a user types them: ``sipfbm run --excite ... --log`` and then
``sipfbm identify LOG``. The loop's log (its jitter and its skipped deadlines) is read and fitted.

How well such a log identifies the rig is measured in docs/identification.md; here the fit must
explain the logged torques (R^2 0.977-0.991 measured on 12 s logs of Table 1's rig).
"""

import json

import pytest

from sipfbm.cli.commands import main

SCENARIO = ('dt = 0.001\ngains = "lqr"\nz0_deg = [0, 0, 0, 90, 0, 0, 0, 0]\n'
            '[sensors]\ncounts_per_rev = [4096, 4096, 4096, 4096]\n')


def test_a_run_log_feeds_identify(capsys, tmp_path):
    scenario = tmp_path / "rig.toml"
    scenario.write_text(SCENARIO)
    log = tmp_path / "run.csv"
    for attempt in range(2):  # a run that a loaded machine stops at its start is run again, once
        code = main(["run", "--scenario", str(scenario), "--rt-priority", "0", "--watchdog-ms", "200",
                     "--duration", "12", "--excite", "multisine,amplitude=0.25,band=0.5-4,phases=random,seed=1",
                     "--log", str(log), "--overwrite", "--json"])
        summary = json.loads(capsys.readouterr().out)
        if code == 0:
            break
    assert code == 0, summary["stop_reason"]
    code = main(["identify", str(log), "--friction", "none", "--cutoff-hz", "30", "--equation-cutoff-hz", "3",
                 "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    report = json.loads(out)
    assert min(report["validation"]["r2"]) > 0.9
