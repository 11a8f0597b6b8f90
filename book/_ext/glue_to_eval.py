"""Convert a chapter's glued numbers to ``{eval}``, which JupyterLab renders too.

    python book/_ext/glue_to_eval.py [--check] [NOTEBOOK ...]   (default: book/*.ipynb)

JupyterLab (with jupyterlab-myst) has no glue: opened with ``make lab``, a
chapter shows ``gn_frozen_err:.1e`` where the page shows ``3.1e-15``. Both
jupyterlab-myst and MyST-NB's inline execution render the ``{eval}`` role,
which evaluates an expression in the notebook's kernel, so the conversion is
mechanical:

* in Markdown cells, ``{glue:text}`name:spec``` and ``{glue}`name``` become
  ``{eval}`glued["name:spec"]```;
* in code cells, ``from myst_nb import glue`` becomes
  ``from bookstyle import glue, glued`` (``bookstyle.glue`` is
  ``myst_nb.glue`` and also keeps the value in ``bookstyle.glued``, which
  formats it as ``{glue:text}`` does; ``... import glue as _glue`` keeps its
  alias).

The book then builds with ``execute_notebooks: inline`` (MyST-NB evaluates
each ``{eval}`` as it reaches it, after the cells above it ran) and
``nb_eval_name_regex`` allowing ``glued["..."]`` (see ``CONFIG`` below).

Because ``{eval}`` runs where the text stands, a number the prose uses before
the cell that glues it (a forward reference, which glue allows) has no value
yet: the script lists such uses and converts nothing in that notebook until
they are fixed (move the glue up, or the sentence down; ``--move-hidden``
does the moves that change neither the page nor the order of execution: a
hidden ``remove-cell`` glue cell with only Markdown between it and the
text). ``--check`` changes
nothing and exits 1 if a notebook still has a glue role or a forward
reference.
"""

from __future__ import annotations

import argparse
import ast
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: What _config.yml needs once the chapters use {eval} (the lead adds it with the conversion).
CONFIG = """\
execute:
  execute_notebooks: inline     # {eval} needs a live kernel while the page is read
sphinx:
  config:
    nb_eval_name_regex: '^glued\\["[^"\\\\]+"\\]$'
"""

# glued is read only by the text's {eval} roles, which ruff does not see
NOQA = "  # noqa: F401 (glued: the text's {eval})"
ROLE = re.compile(r"\{glue(?::text)?\}`([^`]+)`")
IMPORT = re.compile(r"^from myst_nb import glue( as (\w+))?[ \t]*$", re.MULTILINE)
# glue("name", ...), glue('name', ...), glue(f"{x}_err", ...); also a local alias such as _glue(
GLUE_CALL = re.compile(r"\b_?glue\(\s*(f?)([\"'])(.*?)\2")


def _source(cell):
    return "".join(cell.get("source", []))


def _set_source(cell, text):
    cell["source"] = text.splitlines(keepends=True)


def _key_pattern(is_f, key):
    """A regex for the names a glue call can produce (f-string fields match anything)."""
    if not is_f:
        return re.compile(re.escape(key) + r"\Z")
    parts = re.split(r"\{[^{}]*\}", key)
    return re.compile(".+".join(re.escape(p) for p in parts) + r"\Z")


GLUE_NAMES = ("glue", "_glue")


def _parse(text):
    """The cell's AST (IPython magics and shell lines blanked), or None."""
    lines = ["" if ln.lstrip().startswith(("%", "!")) else ln for ln in text.splitlines()]
    try:
        return ast.parse("\n".join(lines))
    except SyntaxError:
        return None


ARG = "\x00"   # stands for a glue wrapper's first argument in its templates


def _name_pattern(node, params=()):
    """A regex source for the names ``node`` (a glue call's first argument) can take, or None.

    A string gives itself; an f-string matches anything where it is not
    literal (``f"rep_c1_{k}"`` -> ``rep_c1_.+``); a parameter of a glue
    wrapper (``params``) gives ``ARG``, and ``+`` joins them
    (``name + "_s"`` -> ``ARG_s``). A name the code computes some other way
    (a variable) gives None.
    """
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return re.escape(node.value)
    if isinstance(node, ast.JoinedStr):
        return "".join(re.escape(v.value) if isinstance(v, ast.Constant) else ".+" for v in node.values)
    if isinstance(node, ast.Name) and node.id in params:
        return ARG
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        left, right = _name_pattern(node.left, params), _name_pattern(node.right, params)
        if left is not None and right is not None:
            return left + right
    return None


def _callee(node):
    return node.func.id if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) else None


def glue_wrappers(trees):
    """{function name: templates of the names it glues} for ``glue`` and the notebook's glue wrappers.

    A wrapper is a function the notebook defines that glues under (a name
    built from) its first argument, such as reproducing's ``gtext(name, x)``
    (``glue(name, sig(x))``: template ``ARG``) or hessian's
    ``glue(name, value)`` (``_glue(name, ...)`` and ``_glue(name + "_s", ...)``:
    templates ``ARG`` and ``ARG_s``). Its calls are glue sites too.
    """
    templates = {name: {ARG} for name in GLUE_NAMES}
    changed = True
    while changed:
        changed = False
        for tree in trees:
            for fn in ast.walk(tree):
                if not isinstance(fn, ast.FunctionDef) or not fn.args.args:
                    continue
                first = fn.args.args[0].arg
                for call in ast.walk(fn):
                    inner = templates.get(_callee(call))
                    if not inner or not call.args:
                        continue
                    pat = _name_pattern(call.args[0], (first,))
                    if pat is None or ARG not in pat:
                        continue
                    new = {t.replace(ARG, pat) for t in inner} - templates.setdefault(fn.name, set())
                    if new:
                        templates[fn.name] |= new
                        changed = True
    return templates


def glue_sites(nb):
    """[(cell index, pattern)] of every glue call in the code cells, in order.

    A call to ``glue`` or to a glue wrapper (``glue_wrappers``) whose name is
    a string, an f-string (``f"rep_vi_{nn}"`` in a loop: every name it can
    give matches) or a sum of these is a site, for each name the wrapper
    makes of it; the wrapper's own inner call (``glue(name, ...)``) is not.
    A cell that does not parse falls back to a regex for ``glue("name"`` /
    ``glue(f"..."``.
    """
    cells = [(i, c) for i, c in enumerate(nb["cells"]) if c["cell_type"] == "code"]
    trees = {i: _parse(_source(c)) for i, c in cells}
    wrappers = glue_wrappers([t for t in trees.values() if t is not None])
    sites = []
    for i, cell in cells:
        tree = trees[i]
        if tree is None:
            for m in GLUE_CALL.finditer(_source(cell)):
                sites.append((i, _key_pattern(m.group(1) == "f", m.group(3))))
            continue
        for call in ast.walk(tree):
            if _callee(call) in wrappers and call.args:
                pat = _name_pattern(call.args[0])
                if pat is not None:
                    sites += [(i, re.compile(t.replace(ARG, pat) + r"\Z")) for t in wrappers[_callee(call)]]
    return sites


def _bases(name, templates):
    """The names a glue wrapper may have been called with to glue ``name`` (``x_s`` -> ``x_s``, ``x``)."""
    out = [name]
    for t in sorted(templates):
        m = re.fullmatch(re.escape(t).replace(re.escape(ARG), "(.+)"), name)
        if m and m.group(1) not in out:
            out.append(m.group(1))
    return out


def forward_references(nb):
    """[(markdown cell, name, first glue cell or None)] for uses before (or without) a glue.

    A name is glued where a glue site (``glue_sites``) matches it or, for a
    ``glue(key, ...)`` in a loop over names the code spells out, where the
    name (or what a wrapper makes it from) first stands in the code as a
    string or a keyword argument. Names built at run time that the code does
    not spell out cannot be placed here; the book's build and
    tests/test_lab.py fail on them (``glued[...]`` raises KeyError).
    """
    sites = glue_sites(nb)
    cells = [(j, c) for j, c in enumerate(nb["cells"]) if c["cell_type"] == "code"]
    code = [(j, _source(c)) for j, c in cells]
    trees = [t for t in (_parse(src) for _, src in code) if t is not None]
    templates = set().union(*glue_wrappers(trees).values())
    bad = []
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] != "markdown":
            continue
        for m in ROLE.finditer(_source(cell)):
            name = m.group(1).partition(":")[0].strip()
            first = next((j for j, pat in sites if pat.match(name)), None)
            for base in _bases(name, templates):
                # glued in a loop over a dict: the name stands in the code as a string or a keyword
                named = re.compile(rf"([\"']){re.escape(base)}\1|\b{re.escape(base)}\s*=(?!=)")
                literal = next((j for j, src in code if named.search(src)), None)
                if literal is not None and (first is None or literal < first):
                    first = literal
            if first is None or first > i:
                bad.append((i, name, first))
    return bad


def _tags(cell):
    return set(cell.get("metadata", {}).get("tags", []))


def _split_title(nb):
    """Split the first cell after its ``# Title`` line; True if it was split.

    The chapter's first cell must stay its title (tests/test_notebooks.py),
    so a hidden glue cell moves between the title and the text below it.
    """
    cell = nb["cells"][0]
    lines = _source(cell).splitlines(keepends=True)
    at = next((k for k, ln in enumerate(lines) if ln.startswith("# ")), None)
    rest = "".join(lines[at + 1:]).lstrip("\n") if at is not None else ""
    if cell["cell_type"] != "markdown" or not rest.strip():
        return False
    _set_source(cell, "".join(lines[:at + 1]).rstrip("\n"))
    new = {"cell_type": "markdown", "metadata": {}, "source": []}
    if "id" in cell:
        new["id"] = cell["id"] + "-text"
    _set_source(new, rest)
    nb["cells"].insert(1, new)
    return True


def move_hidden_glue_up(nb):
    """Fix the forward references that a move cannot change: number of cells moved.

    When the cell that glues a name the text uses is a hidden code cell
    (``remove-cell``: no output on the page) and only Markdown cells stand
    between the text and it, moving it up to just before the text changes
    neither the page nor what runs before what. The text of the title cell
    is split from its title first (the title stays the first cell).
    """
    moved = 0
    while True:
        for i, _name, j in forward_references(nb):
            if j is None or j <= i:
                continue
            cells = nb["cells"]
            between = cells[i + 1:j]
            if "remove-cell" in _tags(cells[j]) and all(c["cell_type"] == "markdown" for c in between):
                if i == 0:
                    if not _split_title(nb):
                        continue
                    break   # the indices moved: look again
                cells.insert(i, cells.pop(j))
                moved += 1
                break
        else:
            return moved


def convert(nb):
    """Convert ``nb`` in place; number of roles converted."""
    n = 0
    for cell in nb["cells"]:
        text = _source(cell)
        if cell["cell_type"] == "markdown":
            new, k = ROLE.subn(lambda m: '{eval}`glued["' + m.group(1).strip() + '"]`', text)
            n += k
        elif cell["cell_type"] == "code":
            new = IMPORT.sub(lambda m: f"from bookstyle import glue{m.group(1) or ''}, glued{NOQA}", text)
        else:
            continue
        if new != text:
            _set_source(cell, new)
    return n


def dumps(nb):
    return json.dumps(nb, indent=1, ensure_ascii=False) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true",
                    help="change nothing; exit 1 if a glue role or a forward reference is left")
    ap.add_argument("--move-hidden", action="store_true",
                    help="first move hidden (remove-cell) glue cells above the text that uses them, "
                         "where only Markdown stands between")
    ap.add_argument("notebooks", nargs="*", type=Path)
    args = ap.parse_args(argv)
    paths = args.notebooks or sorted((ROOT / "book").glob("*.ipynb"))
    status = 0
    for path in paths:
        nb = json.loads(path.read_text(encoding="utf-8"))
        moved = move_hidden_glue_up(nb) if args.move_hidden and not args.check else 0
        if moved:
            print(f"{path}: moved {moved} hidden glue cell(s) above the text that uses them")
        fwd = forward_references(nb)
        for i, name, first in fwd:
            where = f"glued in cell {first}" if first is not None else "glued nowhere in this notebook"
            print(f"{path}: cell {i} uses {name!r} before it is glued ({where})", file=sys.stderr)
        left = sum(len(ROLE.findall(_source(c))) for c in nb["cells"] if c["cell_type"] == "markdown")
        if args.check:
            if left or fwd:
                print(f"{path}: {left} glue role(s) left, {len(fwd)} forward reference(s)", file=sys.stderr)
                status = 1
            continue
        if fwd:
            print(f"{path}: not converted ({len(fwd)} forward reference(s) to fix first)", file=sys.stderr)
            status = 1
            continue
        n = convert(nb)
        if n or moved:
            path.write_text(dumps(nb), encoding="utf-8")
        print(f"{path}: {n} glue role(s) -> {{eval}}")
    if not args.check and status == 0:
        print("\nThe book's _config.yml then needs:\n" + CONFIG)
    return status


if __name__ == "__main__":
    sys.exit(main())
