"""The chapters' numbers come from ``{eval}`` (book/_ext/glue_to_eval.py), which JupyterLab renders too.

``glue_to_eval.py`` converts ``{glue:text}`name:spec``` to
``{eval}`glued["name:spec"]``` and refuses a forward reference (the text
using a number before the cell that glues it: ``{eval}`` runs where the text
stands). These tests check that the book has no glue role or forward
reference left, and how the script finds the cell that glues a name: a
string, an f-string in a loop, a wrapper such as reproducing's ``gtext`` or
hessian's ``glue`` (which also glues ``name + "_s"``), or a loop over names
the code spells out.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "book" / "_ext" / "glue_to_eval.py"

_spec = importlib.util.spec_from_file_location("glue_to_eval", SCRIPT)
g2e = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(g2e)


def _md(text):
    return {"cell_type": "markdown", "metadata": {}, "source": [text]}


def _code(text, tags=()):
    return {"cell_type": "code", "metadata": {"tags": list(tags)} if tags else {}, "source": [text],
            "outputs": [], "execution_count": None}


def _nb(*cells):
    return {"cells": list(cells), "metadata": {}, "nbformat": 4, "nbformat_minor": 5}


def test_the_book_has_no_glue_role_and_no_forward_reference():
    res = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-4000:]


def test_names_glued_by_wrappers_and_fstrings_in_loops_are_found():
    nb = _nb(
        _code("from myst_nb import glue\n\n"
              "def gtext(name, x, digits=3):\n    glue(name, f'{x:.{digits}g}', display=False)\n\n"
              "def small(name, value):\n    gtext(name, value)\n    if value < 1e-6:\n"
              "        glue(name + '_s', '< 1e-15', display=False)\n"),
        _code("for k, v in dict(gn=1.0, newton=2.0).items():\n    gtext(f'rep_c1_{k}', v)\n"
              "small('tiny', 1e-17)\n"
              "for key, val in dict(hess_a=1.0, hess_b=2.0).items():\n    glue(key, val)\n"
              "%time x = 1\n"),
        _md("{glue:text}`rep_c1_gn` and {glue:text}`tiny_s` and {glue:text}`hess_b:.2f`."),
        _md("{glue:text}`later` is glued below; {glue:text}`nowhere` nowhere."),
        _code("glue('later', 3)", tags=["remove-cell"]),
    )
    bad = {(i, name): first for i, name, first in g2e.forward_references(nb)}
    assert bad == {(3, "later"): 4, (3, "nowhere"): None}
    # --move-hidden moves the hidden glue cell above the text (nothing but Markdown between)
    assert g2e.move_hidden_glue_up(nb) == 1
    assert [(i, n) for i, n, _ in g2e.forward_references(nb)] == [(4, "nowhere")]


def test_conversion_keeps_the_spec_and_the_import():
    nb = _nb(_code("from myst_nb import glue as _glue\n"), _code("from myst_nb import glue\n"),
             _md("x = {glue:text}`a:.3g`, y = {glue}`b`."))
    assert g2e.convert(nb) == 2
    src = ["".join(c["source"]) for c in nb["cells"]]
    assert src[0] == "from bookstyle import glue as _glue, glued" + g2e.NOQA + "\n"
    assert src[1] == "from bookstyle import glue, glued" + g2e.NOQA + "\n"
    assert src[2] == 'x = {eval}`glued["a:.3g"]`, y = {eval}`glued["b"]`.'


def test_a_glue_cell_moves_between_the_title_and_its_text():
    nb = _nb(_md("(sec-x)=\n# Title\n\nThe error is {glue:text}`err:.1e`."),
             _code("glue('err', 1e-15)", tags=["remove-cell"]), _md("## Next"))
    assert g2e.move_hidden_glue_up(nb) == 1
    src = ["".join(c["source"]) for c in nb["cells"]]
    assert src[0] == "(sec-x)=\n# Title" and src[1] == "glue('err', 1e-15)"
    assert src[2] == "The error is {glue:text}`err:.1e`." and not g2e.forward_references(nb)
