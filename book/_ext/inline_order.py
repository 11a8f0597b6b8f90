"""Make MyST-NB's inline execution read ``{eval}`` values where JupyterLab does.

With ``execute_notebooks: inline`` MyST-NB executes a notebook while it
renders it: a code cell runs when the renderer reaches it (with every cell
before it), and an ``{eval}`` role is evaluated when its Markdown cell is
rendered. Two things then differ from a reader's "Run All" in JupyterLab,
and this extension fixes both:

* A ``remove-cell`` code cell is never rendered, so it ran only when the
  next *shown* code cell was reached: a sentence right after a hidden cell
  that glues its numbers (the book's convention) asked for them before they
  existed (``KeyError: nothing glued as ...``). Here the inline client runs
  every cell up to each Markdown cell before that cell is rendered (it
  skips non-code cells).
* MyST-NB evaluates the expression as a cell of its own without storing it
  in the kernel's history, and IPython silences a result when the *last
  stored* cell ends with ``;`` (``fig.legend(...);``): the number after such
  a figure came back empty ("does not return any outputs"). Here the
  expression is shown with ``display(...)``, which no ``;`` silences.

Other execution modes are not affected (their ``code_cell_outputs`` only
reads stored outputs, and they have no kernel to evaluate in).
"""

from __future__ import annotations

import re

from myst_nb.core.execute.base import EvalNameError
from myst_nb.core.execute.inline import NotebookClientInline
from myst_nb.core.render import MditRenderMixin

_render_markdown = MditRenderMixin.render_nb_cell_markdown


def render_nb_cell_markdown(self, token):
    client = getattr(self, "nb_client", None)
    index = token.meta.get("index") if token.meta else None
    if isinstance(client, NotebookClientInline) and index is not None:
        client.code_cell_outputs(index)   # runs every cell up to this one
    return _render_markdown(self, token)


def eval_variable(self, name):
    if not re.match(self.nb_config.eval_name_regex, name):
        raise EvalNameError(name)
    return self._client.eval_expression(f"__import__('IPython').display.display({name})")


def setup(app):
    MditRenderMixin.render_nb_cell_markdown = render_nb_cell_markdown
    NotebookClientInline.eval_variable = eval_variable
    return {"parallel_read_safe": True, "parallel_write_safe": True}
