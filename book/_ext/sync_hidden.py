"""Keep JupyterLab's collapsed cells in sync with the book's hiding tags.

    python book/_ext/sync_hidden.py [--check] [NOTEBOOK ...]   (default: book/*.ipynb)

The book hides a cell with a tag (``remove-cell``, ``remove-input``,
``hide-input``...; see book/_ext/README.md), which Jupyter Book reads but
JupyterLab does not: opened with ``make lab``, every setup, ``glue`` and
``assert`` cell would stand open between the paragraphs. JupyterLab collapses
a cell's source or outputs when ``metadata.jupyter.source_hidden`` /
``outputs_hidden`` is true, so this script sets those from the tags:

=====================  ==============  ===============
tag                    source_hidden   outputs_hidden
=====================  ==============  ===============
``remove-cell``        yes             yes
``hide-cell``          yes             yes
``remove-input``       yes
``hide-input``         yes
``remove-output``                      yes
``hide-output``                        yes
=====================  ==============  ===============

The code cells of a solution (between its ``solution-start`` and
``solution-end`` Markdown cells) are collapsed whole, as the book's page
shows them only inside the solution's closed dropdown.

A cell with none of these tags (and outside a solution) has neither key (the script removes stale
ones), so running it twice changes nothing. ``--check`` changes nothing and
exits 1, listing the cells out of sync (tests/test_sync_hidden.py runs it on
the book). Notebooks are written as the book stores them:
``json.dumps(nb, indent=1, ensure_ascii=False)`` plus a newline, and only when
something changed.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

HIDES_SOURCE = {"remove-cell", "hide-cell", "remove-input", "hide-input"}
HIDES_OUTPUTS = {"remove-cell", "hide-cell", "remove-output", "hide-output"}


SOLUTION_START = re.compile(r"^\s*(```+|:::+)\{solution-start\}", re.MULTILINE)
SOLUTION_END = re.compile(r"^\s*(```+|:::+)\{solution-end\}", re.MULTILINE)


def wanted(cell, in_solution=False):
    """``{"source_hidden": bool, "outputs_hidden": bool}`` that the cell's tags ask for.

    A code cell of a solution (between the Markdown cells of
    ``solution-start`` and ``solution-end``) is collapsed whole, as the page
    shows it only when the solution's dropdown is opened.
    """
    tags = set(cell.get("metadata", {}).get("tags", []))
    solution = in_solution and cell.get("cell_type") == "code"
    return {"source_hidden": solution or bool(tags & HIDES_SOURCE),
            "outputs_hidden": solution or bool(tags & HIDES_OUTPUTS)}


def solution_flags(nb):
    """For each cell, whether it stands inside a gated solution."""
    flags, inside = [], False
    for cell in nb.get("cells", []):
        src = "".join(cell.get("source", [])) if cell.get("cell_type") == "markdown" else ""
        if SOLUTION_START.search(src):
            inside = True
        flags.append(inside and cell.get("cell_type") == "code")
        if SOLUTION_END.search(src):
            inside = False
    return flags


def sync_cell(cell, in_solution=False):
    """Set the cell's ``metadata.jupyter`` from its tags; True if anything changed."""
    meta = cell.setdefault("metadata", {})
    before = json.dumps(meta, sort_keys=True)
    jup = dict(meta.get("jupyter", {}))
    for key, on in wanted(cell, in_solution).items():
        if on:
            jup[key] = True
        else:
            jup.pop(key, None)
    if jup:
        meta["jupyter"] = jup
    else:
        meta.pop("jupyter", None)
    return json.dumps(meta, sort_keys=True) != before


def out_of_sync(nb):
    """Indices of the cells whose ``metadata.jupyter`` differs from what their tags ask."""
    bad = []
    for i, (cell, sol) in enumerate(zip(nb.get("cells", []), solution_flags(nb))):
        jup = cell.get("metadata", {}).get("jupyter", {})
        for key, on in wanted(cell, sol).items():
            if bool(jup.get(key, False)) != on or (not on and key in jup):
                bad.append((i, key, on))
    return bad


def dumps(nb):
    return json.dumps(nb, indent=1, ensure_ascii=False) + "\n"


def sync_file(path, check=False):
    """Sync one notebook (or, with ``check``, only report): list of problem strings."""
    text = Path(path).read_text(encoding="utf-8")
    nb = json.loads(text)
    bad = out_of_sync(nb)
    if check:
        return [f"{path}: cell {i} ({_head(nb['cells'][i])}): {key} should be {on}" for i, key, on in bad]
    changed = False
    for cell, sol in zip(nb.get("cells", []), solution_flags(nb)):
        changed |= sync_cell(cell, sol)
    if changed and dumps(nb) != text:
        Path(path).write_text(dumps(nb), encoding="utf-8")
    return []


def _head(cell):
    src = "".join(cell.get("source", [])).strip().splitlines()
    return repr(src[0][:50]) if src else "empty"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 if a notebook is out of sync")
    ap.add_argument("notebooks", nargs="*", type=Path)
    args = ap.parse_args(argv)
    paths = args.notebooks or sorted((ROOT / "book").glob("*.ipynb"))
    problems = []
    for p in paths:
        problems += sync_file(p, check=args.check)
    if problems:
        print(f"{len(problems)} cell(s) whose collapsed state does not match their tags "
              "(run: python book/_ext/sync_hidden.py):", file=sys.stderr)
        print("\n".join("  " + p for p in problems), file=sys.stderr)
        return 1
    if args.check:
        print(f"{len(paths)} notebook(s): every cell's collapsed state matches its tags")
    return 0


if __name__ == "__main__":
    sys.exit(main())
