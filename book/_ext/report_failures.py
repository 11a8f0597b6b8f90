"""Say plainly why `make book` failed: which notebook, which cell, where the log is.

Reads the Jupyter Book build log (``_build/book.log``), lists every notebook
that failed to execute with the failing cell and the error from its report
under ``_build/html/reports/``, then every other Sphinx warning or error
(``-W`` turns each into a failure). Exits 1.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _cell_and_error(report: Path) -> tuple[str, str]:
    text = ANSI.sub("", report.read_text(encoding="utf-8", errors="replace"))
    cell = re.search(r"executing the following cell:\n-+\n(.*?)\n-+\n", text, re.S)
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    error = lines[-1] if lines else "(empty report)"
    return (cell.group(1).strip() if cell else "(cell source not in the report)"), error


def main(log_path: str) -> int:
    log = ANSI.sub("", Path(log_path).read_text(encoding="utf-8", errors="replace"))
    reports = re.findall(r"^(\S+?\.(?:ipynb|md)): WARNING: Notebook exception traceback saved in: (\S+)", log, re.M)
    print("\n" + "=" * 78)
    print("make book FAILED")
    for notebook, report in reports:
        cell, error = _cell_and_error(Path(report))
        print(f"\n* notebook {notebook} stopped at this cell:\n")
        print("    " + cell.replace("\n", "\n    "))
        print(f"\n  error: {error}\n  full traceback: {report}")
    warnings = [ln for ln in log.splitlines()
                if re.search(r"\b(WARNING|ERROR|CRITICAL)\b", ln) and "[mystnb.exec]" not in ln
                and "Executing notebook failed" not in ln and "IPKernelApp" not in ln]
    if warnings:
        print(f"\n* {len(warnings)} Sphinx warning(s) or error(s) (the build runs with -W):")
        for ln in warnings[:50]:
            print("    " + ln.strip())
        if len(warnings) > 50:
            print(f"    ... and {len(warnings) - 50} more in {log_path}")
    if not reports and not warnings:
        print(f"\nno notebook failure or warning found; see the full log: {log_path}")
    print("=" * 78)
    return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "_build/book.log"))
