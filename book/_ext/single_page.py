"""Let Sphinx's ``singlehtml`` builder (``make pdf``) render every node the HTML pages render.

Sphinx looks up the visitors of extension nodes under the builder's *name*
and falls back to its *format* (``html``) only when no extension registered
anything for that name. sphinx-exercise registers its nodes for
``singlehtml`` too, so the fallback is lost and MyST-NB's hidden-input node
(``HideCodeCellNode``, tag ``hide-input``) fails with "unknown node type".
On ``builder-inited`` this copies each ``html`` visitor that ``singlehtml``
lacks. Nothing changes for the ``html`` builder.
"""

from __future__ import annotations


def _share_html_visitors(app):
    if app.builder.name != "singlehtml":
        return
    handlers = app.registry.translation_handlers
    single = handlers.setdefault("singlehtml", {})
    for node, visitors in handlers.get("html", {}).items():
        single.setdefault(node, visitors)


def setup(app):
    app.connect("builder-inited", _share_html_visitors)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
