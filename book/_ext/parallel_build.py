"""Run ``jupyter-book build`` with Sphinx's parallel read (``-j``), which its CLI does not expose.

    python book/_ext/parallel_build.py JOBS [jupyter-book build arguments...]

Jupyter Book 1.x passes ``jobs=1`` to Sphinx unconditionally; myst-nb, which
executes each notebook while Sphinx reads it, is parallel-read safe, so with
``JOBS = 2`` two notebooks execute at once. Everything else is the CLI's own.
"""

import sys

import jupyter_book.cli.main as cli
import jupyter_book.sphinx as jb_sphinx


def main():
    jobs = int(sys.argv.pop(1))
    build = jb_sphinx.build_sphinx

    def build_sphinx(*args, **kwargs):
        kwargs["jobs"] = jobs
        return build(*args, **kwargs)

    jb_sphinx.build_sphinx = build_sphinx  # the CLI imports it when it runs
    cli.main(prog_name="jupyter-book")


if __name__ == "__main__":
    main()
