"""Hygiene checks for the book's notebooks and its build configuration.

These run without executing any notebook: `make test` runs the notebooks
themselves afterwards (pytest --nbval-lax book/), and `make book` executes
them again while building the HTML.
"""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"
SKIP_PARTS = {"_build", ".ipynb_checkpoints", "jupyter_execute", ".jupyter_cache"}


def _notebooks() -> list[Path]:
    return sorted(
        p
        for p in BOOK.rglob("*.ipynb")
        if not SKIP_PARTS.intersection(p.relative_to(ROOT).parts)
    )


def _toc_files() -> list[str]:
    """Every `root` and `file` entry of _toc.yml, as written (no suffix)."""
    toc = yaml.safe_load((ROOT / "_toc.yml").read_text(encoding="utf-8"))
    found: list[str] = []

    def walk(node):
        if isinstance(node, dict):
            for key, value in node.items():
                if key in ("root", "file") and isinstance(value, str):
                    found.append(value)
                else:
                    walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    walk(toc)
    return found


def _resolve(entry: str) -> Path | None:
    path = ROOT / entry
    if path.suffix and path.is_file():
        return path
    for suffix in (".ipynb", ".md", ".rst"):
        candidate = path.with_name(path.name + suffix)
        if candidate.is_file():
            return candidate
    return None


NOTEBOOKS = _notebooks()
NB_IDS = [str(p.relative_to(ROOT)) for p in NOTEBOOKS]


def _read(path: Path):
    return nbformat.read(path, as_version=4)


def test_there_are_notebooks():
    assert NOTEBOOKS, "no notebooks found under book/"


def test_toc_has_root_and_no_duplicates():
    toc = yaml.safe_load((ROOT / "_toc.yml").read_text(encoding="utf-8"))
    assert toc.get("format") == "jb-book"
    assert toc.get("root") == "book/index"
    files = _toc_files()
    assert len(files) == len(set(files)), f"duplicate _toc.yml entries: {files}"


@pytest.mark.parametrize("entry", _toc_files())
def test_toc_entry_exists(entry):
    assert _resolve(entry) is not None, f"_toc.yml lists {entry!r}, which does not exist"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=NB_IDS)
def test_notebook_is_in_toc(path):
    listed = {_resolve(e) for e in _toc_files()}
    assert path in listed, f"{path.relative_to(ROOT)} is not listed in _toc.yml"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=NB_IDS)
def test_notebook_is_valid_nbformat4(path):
    nb = _read(path)
    assert nb.nbformat == 4
    nbformat.validate(nb)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=NB_IDS)
def test_notebook_kernelspec(path):
    ks = _read(path).metadata.get("kernelspec", {})
    assert ks.get("name") == "python3", f"kernelspec is {ks!r}"
    assert ks.get("language", "python") == "python"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=NB_IDS)
def test_notebook_has_no_outputs(path):
    nb = _read(path)
    dirty = [
        i
        for i, cell in enumerate(nb.cells)
        if cell.cell_type == "code" and (cell.get("outputs") or cell.get("execution_count") is not None)
    ]
    assert not dirty, (
        f"cells {dirty} have stored outputs or execution counts; strip them "
        f"(jupyter nbconvert --clear-output --inplace {path.relative_to(ROOT)})"
    )


@pytest.mark.parametrize("path", NOTEBOOKS, ids=NB_IDS)
def test_notebook_has_a_title_and_code(path):
    nb = _read(path)
    assert nb.cells, "empty notebook"
    first = nb.cells[0]
    # A MyST label line such as "(sec-lqr)=" may precede the title.
    has_title = first.cell_type == "markdown" and any(
        line.startswith("# ") for line in first.source.splitlines()
    )
    assert has_title, "the first cell must be a markdown cell with a '# ' title"
    assert any(c.cell_type == "code" for c in nb.cells), "no code cell (nbval would run nothing)"


PIP_INSTALL = re.compile(r"\bpip3?\s+install\b|\bconda\s+install\b")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=NB_IDS)
def test_notebook_does_not_install_packages(path):
    nb = _read(path)
    bad = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and PIP_INSTALL.search(c.source)]
    assert not bad, f"cells {bad} install packages; add them to requirements.txt instead"


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.txt").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9_.\-]+)==([A-Za-z0-9_.+\-!]+)", line)
        assert m, f"requirements.txt line is not an exact '==' pin: {line!r}"
        pins[re.sub(r"[-_.]+", "-", m.group(1)).lower()] = m.group(2)
    return pins


def test_requirements_pin_torch_and_jupyter_book():
    pins = _pins()  # every line an exact '==' pin
    assert "torch" in pins and "+" not in pins["torch"]  # the local +cpu wheel matches the plain pin
    assert "jupyter-book" in pins and pins["jupyter-book"].split(".")[0] == "1"
    for name in ("numpy", "scipy", "matplotlib", "nbval", "pytest", "hypothesis",
                 "control", "ipykernel", "sphinx-mathjax-offline", "sphinxcontrib-bibtex"):
        assert name in pins, f"requirements.txt does not pin {name}"
    assert "lqrlib" not in pins


def test_config_fails_on_cell_errors():
    cfg = yaml.safe_load((ROOT / "_config.yml").read_text(encoding="utf-8"))
    execute = cfg["execute"]
    assert execute["allow_errors"] is False
    # A failing cell is a myst-nb warning naming the notebook and its report
    # (not a Sphinx crash); the build must then fail on warnings.
    assert execute.get("raise_on_error") is False
    # inline: MyST-NB runs each notebook as it reads it, and evaluates the
    # prose's {eval} roles in its kernel (book/_ext/glue_to_eval.py)
    assert execute["execute_notebooks"] in ("force", "cache", "inline")
    assert cfg["only_build_toc_files"] is True
    assert "sphinx-mathjax-offline" in cfg["sphinx"]["extra_extensions"]
