"""JupyterLab collapses the cells the book hides (book/_ext/sync_hidden.py).

The book hides plumbing with tags (remove-cell, remove-input, hide-input);
JupyterLab reads ``metadata.jupyter.source_hidden``/``outputs_hidden``
instead. ``python book/_ext/sync_hidden.py`` keeps the second in sync with the
first; this test fails, naming the cells, when a notebook was edited without
running it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "book" / "_ext" / "sync_hidden.py"


def _cell(tags=(), **jupyter):
    meta = {"tags": list(tags)} if tags else {}
    if jupyter:
        meta["jupyter"] = dict(jupyter)
    return {"cell_type": "code", "metadata": meta, "source": ["x = 1\n"], "outputs": [], "execution_count": None}


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_every_notebook_is_in_sync():
    res = _run("--check")
    assert res.returncode == 0, res.stderr[-4000:]


def test_tags_map_to_collapsed_source_and_outputs(tmp_path):
    nb = {"cells": [_cell(["remove-cell"]), _cell(["remove-input"]), _cell(["hide-input"]),
                    _cell(["hide-output"]), _cell(),
                    _cell(source_hidden=True, outputs_hidden=True),   # stale: no tag any more
                    _cell(["remove-input"], outputs_hidden=True, foo="kept")],
          "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    path = tmp_path / "nb.ipynb"
    path.write_text(json.dumps(nb, indent=1) + "\n", encoding="utf-8")
    res = _run("--check", path)
    assert res.returncode == 1 and "cell 0" in res.stderr and "cell 5" in res.stderr
    assert _run(path).returncode == 0
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    got = [c["metadata"].get("jupyter", {}) for c in cells]
    assert got == [{"source_hidden": True, "outputs_hidden": True}, {"source_hidden": True},
                   {"source_hidden": True}, {"outputs_hidden": True}, {}, {},
                   {"source_hidden": True, "foo": "kept"}]
    assert "jupyter" not in cells[4]["metadata"] and "jupyter" not in cells[5]["metadata"]
    # idempotent: a second run writes nothing, and --check passes
    text = path.read_text(encoding="utf-8")
    assert _run(path).returncode == 0 and path.read_text(encoding="utf-8") == text
    assert _run("--check", path).returncode == 0


def test_solution_code_cells_are_collapsed(tmp_path):
    def md(text):
        return {"cell_type": "markdown", "metadata": {}, "source": [text]}

    nb = {"cells": [_cell(), md("```{solution-start} ex-a\n:class: dropdown\n```\n\nText."), _cell(),
                    _cell(["remove-cell"]), md("```{solution-end}\n```\n"), _cell()],
          "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    path = tmp_path / "nb.ipynb"
    path.write_text(json.dumps(nb, indent=1) + "\n", encoding="utf-8")
    assert _run(path).returncode == 0
    got = [c["metadata"].get("jupyter", {}) for c in json.loads(path.read_text(encoding="utf-8"))["cells"]]
    both = {"source_hidden": True, "outputs_hidden": True}
    assert got == [{}, {}, both, both, {}, {}]
