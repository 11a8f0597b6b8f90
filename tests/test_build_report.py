"""`make book` says which notebook and cell failed (book/_ext/report_failures.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "book" / "_ext" / "report_failures.py"

REPORT = """Traceback (most recent call last):
  File "nbclient/client.py", line 918, in _check_raise_for_error
nbclient.exceptions.CellExecutionError: An error occurred while executing the following cell:
------------------
x = 1
assert x == 2, "the claim no longer holds"
------------------

\x1b[31mAssertionError\x1b[39m: the claim no longer holds
"""


def _run(tmp_path, log_text):
    log = tmp_path / "book.log"
    log.write_text(log_text, encoding="utf-8")
    return subprocess.run([sys.executable, str(SCRIPT), str(log)], capture_output=True, text=True)


def test_report_names_notebook_cell_and_error(tmp_path):
    report = tmp_path / "reports" / "book" / "pendulum.err.log"
    report.parent.mkdir(parents=True)
    report.write_text(REPORT, encoding="utf-8")
    log = (
        "reading sources... book/pendulum\n"
        "\x1b[91m/repo/book/pendulum.ipynb: WARNING: Executing notebook failed: CellExecutionError\n"
        "Traceback ... [mystnb.exec]\x1b[39;49;00m\n"
        "\x1b[91m/repo/book/pendulum.ipynb: WARNING: Notebook exception traceback saved in: "
        f"{report} [mystnb.exec]\x1b[39;49;00m\n"
        "/repo/book/lqr.ipynb:12: WARNING: unknown document: 'nowhere'\n"
        "build finished with problems, 3 warnings.\n"
    )
    out = _run(tmp_path, log)
    assert out.returncode == 1
    assert "notebook /repo/book/pendulum.ipynb stopped at this cell" in out.stdout
    assert 'assert x == 2, "the claim no longer holds"' in out.stdout
    assert "error: AssertionError: the claim no longer holds" in out.stdout
    assert str(report) in out.stdout
    assert "unknown document: 'nowhere'" in out.stdout
    assert "\x1b[" not in out.stdout  # colour codes stripped


def test_report_without_a_notebook_failure_points_to_the_log(tmp_path):
    out = _run(tmp_path, "something else went wrong\n")
    assert out.returncode == 1
    assert "see the full log" in out.stdout
