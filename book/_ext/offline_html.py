"""Keep the built HTML self-contained.

Jupyter Book always loads ``sphinx_thebe``, which adds an inline script
declaring ``const THEBE_JS_URL = "https://unpkg.com/..."`` once per
``env-before-read-docs`` event. With ``--all`` that event fires twice, the
``const`` is declared twice, and every page logs ``SyntaxError: Identifier
'THEBE_JS_URL' has already been declared``. Thebe is off in this book (no
kernels from the network), so its scripts are dropped from every page.
"""

from __future__ import annotations


def _is_thebe(script) -> bool:
    filename = getattr(script, "filename", None) or ""
    body = (getattr(script, "attributes", None) or {}).get("body", "") or ""
    return "thebe" in filename or "THEBE_JS_URL" in body


def _drop_thebe(app, pagename, templatename, context, doctree):
    scripts = context.get("script_files")
    if scripts:
        context["script_files"] = [s for s in scripts if not _is_thebe(s)]


def setup(app):
    # run after sphinx-thebe and the theme have added their files
    app.connect("html-page-context", _drop_thebe, priority=900)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
