# Jupyter Book 1.x configuration. Build from the repository root:
#   make book   (= .venv/bin/jupyter-book build . --all -W --keep-going)
title: Second-order policy gradient for the LQR
author: The lqrlib authors
copyright: "2026"
logo: ""

# Only the files listed in _toc.yml are part of the book.
only_build_toc_files: true
exclude_patterns:
  - .venv
  - .ci
  - .git
  - .pytest_cache
  - .hypothesis
  - "*.egg-info"
  - _build
  - lqrlib
  - tests
  - bench
  - README.md
  - "**.ipynb_checkpoints"
  - "**/.ipynb_checkpoints"
  - book/_ext

execute:
  # Every build runs every notebook from scratch: a figure in the book is
  # always what the code in the book produces today. inline: MyST-NB runs the
  # notebook while it reads it, so the prose's {eval}`glued["name:spec"]`
  # roles are evaluated in its kernel after the cells above them (the same
  # roles JupyterLab's jupyterlab-myst fills in; book/_ext/glue_to_eval.py,
  # book/_ext/inline_order.py)
  execute_notebooks: inline
  timeout: 300            # seconds per cell
  allow_errors: false     # a cell that raises stops its notebook; myst-nb then
  raise_on_error: false   # logs a warning naming it and its report (not a Sphinx
                          # crash), and -W fails the build: see book/_ext/report_failures.py
  show_tb: true           # print the traceback in the build log
  run_in_temp: false      # cwd is the notebook's folder (book/)
  stderr_output: show

parse:
  myst_enable_extensions:
    - amsmath
    - colon_fence
    - deflist
    - dollarmath
    - substitution

# No network anywhere: no launch buttons, no thebe, no repository buttons,
# no comments, no analytics.
launch_buttons:
  notebook_interface: classic
  binderhub_url: ""
  jupyterhub_url: ""
  colab_url: ""
  deepnote_url: ""
  thebe: false

repository:
  url: ""
  path_to_book: ""
  branch: main

html:
  use_edit_page_button: false
  use_repository_button: false
  use_issues_button: false
  use_multitoc_numbering: true
  home_page_in_navbar: true
  comments:
    hypothesis: false
    utterances: false

latex:
  latex_engine: xelatex

# sphinxcontrib-bibtex (loaded by jupyter-book when these keys are set)
bibtex_bibfiles:
  - references.bib
bibtex_reference_style: author_year

sphinx:
  extra_extensions:
    - sphinx.ext.autodoc
    - sphinx.ext.napoleon
    - sphinx.ext.viewcode
    # Bundles MathJax 3 and points mathjax_path at the local copy in
    # _static/mathjax, so math renders with no CDN.
    - sphinx-mathjax-offline
    # Numbered exercises and collapsible solutions (gated form holds code
    # cells: see book/_ext/README.md).
    - sphinx_exercise
    # Numbered theorems, lemmas and proofs ({prf:theorem}, {prf:proof}).
    - sphinx_proof
  # book/_ext/offline_html.py: drops sphinx-thebe's scripts (thebe is off),
  # whose duplicated inline `const THEBE_JS_URL` is a console error on every page.
  local_extensions:
    offline_html: book/_ext/
    # book/_ext/parallel_safe.py: lets `make book` read (and so execute) two notebooks at once
    parallel_safe: book/_ext/
    # book/_ext/single_page.py: the singlehtml builder of `make pdf` renders
    # MyST-NB's hide-input cells as the HTML pages do
    single_page: book/_ext/
    # book/_ext/inline_order.py: with execute_notebooks: inline, a Markdown
    # cell's {eval} roles run after every code cell above it (hidden ones too)
    inline_order: book/_ext/
  config:
    html_theme_options:
      # pydata-sphinx-theme 0.17 adds a search button to a top header that
      # sphinx-book-theme does not expect; the sidebar has one already.
      navbar_persistent: []
    # book/_static/book.css: scroll cues for wide math/code/outputs, the
    # display-math \top fix, readable captions, light mode only (book.js).
    html_static_path: [book/_static]
    html_css_files: [book.css]
    html_js_files: [book.js]
    html_context:
      # An empty default mode logs "Got invalid theme mode" on a first visit.
      default_mode: light
    numfig: true
    math_numfig: true
    math_eqref_format: "({number})"
    nb_merge_streams: true
    # Markdown outputs (display(Markdown(...)): the results tables) are parsed as
    # MyST, which has tables; commonmark, the default, would show them raw
    nb_render_markdown_format: myst
    # {eval}`glued["name:spec"]` (book/_ext/glue_to_eval.py; bookstyle.glued): the only
    # expression the prose may evaluate in the kernel
    nb_eval_name_regex: '^glued\["[^"\\]+"\]$'
    bibtex_default_style: plain
    # numpydoc-style docstrings, read by napoleon
    napoleon_google_docstring: false
    napoleon_numpy_docstring: true
    napoleon_use_rtype: false
    autodoc_member_order: bysource
    autodoc_typehints: description
    # No intersphinx inventories can be fetched (no network).
    intersphinx_mapping: {}
