"""Declare three Jupyter Book extensions parallel-read safe, as they are.

``sphinx_multitoc_numbering`` (numbers sections across parts after reading),
``sphinx_jupyterbook_latex`` (acts only for the LaTeX builder) and
``sphinx-mathjax-offline`` (adds a static path and sets ``mathjax_path``) keep
no per-document state between reads, but do not say so; Sphinx then reads
serially and warns, which ``-W`` turns into a failure.
"""

UNDECLARED = ("sphinx_multitoc_numbering", "sphinx_jupyterbook_latex", "sphinx-mathjax-offline")


def _declare(app, config):
    for name in UNDECLARED:
        ext = app.extensions.get(name)
        if ext is not None:
            ext.parallel_read_safe = True
            ext.parallel_write_safe = True


def setup(app):
    app.connect("config-inited", _declare)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
