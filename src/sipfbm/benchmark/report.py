"""The files of a finished benchmark: ``benchmark.json``, ``scores.csv``, ``comparison.png``.

Written together through :class:`sipfbm.core.outputs.Staged` (nothing half-written).
"""

from __future__ import annotations

from pathlib import Path

from sipfbm.core.outputs import Staged, check_replaceable, dumps

#: The files of a report, in the order they are written.
REPORT_FILES = ("benchmark.json", "scores.csv", "comparison.png")


def scores_csv(result) -> str:
    """One line per (controller, criterion, condition): its success fraction, as CSV text.

    Parameters
    ----------
    result : sipfbm.benchmark.score.BenchmarkResult
    """
    lines = ["controller,criterion,condition,success_fraction"]
    data = result.to_dict()["controllers"]
    for c, entry in data.items():
        for k, crit in entry["criteria"].items():
            for label, s in zip(crit["conditions"], crit["condition_scores"]):
                lines.append(f"{c},{k},{label},{s:.6g}")
    return "\n".join(lines) + "\n"


def check_report_targets(directory: str | Path) -> None:
    """Refuse, before the runs, a report file in ``directory`` that exists and is not a regular file.

    Parameters
    ----------
    directory : str or Path

    Raises
    ------
    sipfbm.core.outputs.OutputError
        Naming the file (see :func:`sipfbm.core.outputs.check_replaceable`).
    """
    for name in REPORT_FILES:
        check_replaceable(Path(directory) / name)


def write_report(result, directory: str | Path, *, figure: bool = True) -> list[Path]:
    """Write the benchmark's JSON, CSV and (``figure``) comparison figure into ``directory``.

    Parameters
    ----------
    result : sipfbm.benchmark.score.BenchmarkResult
    directory : str or Path
    figure : bool
        Draw ``comparison.png``.

    Returns
    -------
    list of Path
        The files written.
    """
    with Staged(directory) as staged:
        staged.write_text(REPORT_FILES[0], dumps(result.to_dict(), indent=2) + "\n")
        staged.write_text(REPORT_FILES[1], scores_csv(result))
        if figure:
            from sipfbm.benchmark.plots import plot_comparison

            fig = plot_comparison(result).figure
            staged.write(REPORT_FILES[2], lambda fh: fig.savefig(fh, format="png", dpi=120), binary=True)
        return staged.commit()
