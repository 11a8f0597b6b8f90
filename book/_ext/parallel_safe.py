"""Make the build's extensions safe for Sphinx's parallel read (``make book``, -j 2).

* ``sphinx_multitoc_numbering`` (numbers sections across parts after
  reading), ``sphinx_jupyterbook_latex`` (acts only for the LaTeX builder) and
  ``sphinx-mathjax-offline`` (adds a static path and sets ``mathjax_path``)
  keep no per-document state between reads, but do not say so; Sphinx then
  reads serially and warns, which ``-W`` turns into a failure. They are
  declared safe.
* sphinx-proof 0.4.1 declares itself parallel-read safe and merges its
  proofs (``env.proof_list``) on ``env-merge-info``, but its ``prf`` domain
  keeps no data and lacks ``merge_domaindata``, which Sphinx calls for every
  domain after each parallel chunk: the build crashed with
  "merge_domaindata must be implemented in ProofDomain". The domain gets a
  ``merge_domaindata`` that merges nothing (there is nothing to merge).
"""

UNDECLARED = ("sphinx_multitoc_numbering", "sphinx_jupyterbook_latex", "sphinx-mathjax-offline")


def _declare(app, config):
    for name in UNDECLARED:
        ext = app.extensions.get(name)
        if ext is not None:
            ext.parallel_read_safe = True
            ext.parallel_write_safe = True


def _merge_nothing(self, docnames, otherdata):
    """The prf domain's data is only its version: sphinx-proof merges env.proof_list itself."""


def setup(app):
    app.connect("config-inited", _declare)
    try:
        from sphinx_proof.domain import ProofDomain
    except ImportError:
        pass
    else:
        if "merge_domaindata" not in ProofDomain.__dict__:
            ProofDomain.merge_domaindata = _merge_nothing
    return {"parallel_read_safe": True, "parallel_write_safe": True}
