# Build and test the book. Everything runs inside .venv (created on demand).
#
#   make venv    create .venv and install requirements.txt + lqrlib (editable)
#   make lint    ruff check (pyflakes, bugbear, pycodestyle, isort, mccabe; pyproject.toml)
#   make test    library tests, then every notebook under book/ with nbval
#   make book    execute every notebook and build the HTML (fails on any
#                warning and on any cell error)
#   make check-html   load every built page in headless Chromium (after make book)
#   make pdf     the whole book as one PDF, _build/pdf/book.pdf (after make book;
#                no notebook runs again); make check-pdf checks it
#   make check-lab    every chapter in JupyterLab, Run All, in headless Chromium
#   make robust  the robustness test at full size (CI runs a documented subset)
#   make fuzz    the library tests and every notebook under the rounding fuzz,
#                three seeds (lqrlib/fuzz.py; CI runs the notebooks under one)
#   make lab     open the notebooks in Jupyter
#   make clean   remove build outputs (keeps .venv); `make distclean` also .venv

SHELL  := /bin/bash
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.stamp

# Notebook runs: nbval executes every cell and fails on any error; --nbval-lax
# compares no outputs (notebooks are stored without outputs).
# --nbval-current-env runs the kernel with this venv's python whatever the
# kernelspec says. Each cell may take at most 300 s (as in _config.yml).
NBVAL_FLAGS := --nbval-lax --nbval-current-env --nbval-cell-timeout=300

# Two pytest-xdist workers (the CI machine has 2 cores), one torch/BLAS thread
# each. Notebooks go whole to one worker (--dist loadfile): their cells share
# a kernel. The chapters also call torch.set_num_threads(1) themselves.
XDIST_FLAGS := -n 2 --dist loadfile
ONE_THREAD  := OMP_NUM_THREADS=1 MKL_NUM_THREADS=1

# Sphinx build: -W turns warnings into errors, --keep-going reports them all.
# Broken {ref}, {eq}, {numref}, {cite} and markdown links warn (and so fail)
# without -n. -n (nitpicky) is left off on purpose: with no intersphinx
# inventories offline, every docstring type such as "torch.Tensor" or
# "optional" would become an unresolvable-reference warning.
JB_FLAGS := --all -W --keep-going
# Sphinx reads (and myst-nb executes) BOOK_JOBS notebooks at once; the
# jupyter-book CLI has no -j, so book/_ext/parallel_build.py passes it through.
BOOK_JOBS ?= 2

export PIP_DISABLE_PIP_VERSION_CHECK := 1
# A non-interactive MPLBACKEND (e.g. Agg) in the environment would replace the
# kernels' inline backend and silently drop every figure from the book.
unexport MPLBACKEND

.PHONY: all venv lint test test-lib test-notebooks book check-html pdf check-pdf check-lab robust fuzz lab clean distclean

all: test book

venv: $(STAMP)

$(STAMP): requirements.txt pyproject.toml
	@test -x $(PY) || { echo "creating $(VENV) with $(PYTHON)"; $(PYTHON) -m venv $(VENV); }
	$(PY) -m pip install -r requirements.txt
	$(PY) -m pip install --no-deps --no-build-isolation -e .
	@touch $@

lint: venv
	$(VENV)/bin/ruff check lqrlib tests bench book

test: test-lib test-notebooks

# tests/test_html.py needs the built book: `make check-html` runs it.
# tests/conftest.py pins torch to one thread per worker.
test-lib: venv
	$(ONE_THREAD) $(PY) -m pytest -n 2 tests/ --ignore=tests/test_html.py --ignore=tests/test_pdf.py \
	  --ignore=tests/test_lab.py

# Every page of _build/html in headless Chromium (skips, saying why, without one).
check-html: book
	$(PY) -m pytest -p no:cacheprovider -rs -n 2 tests/test_html.py

# The robustness test with every perturbation and thread count (slower).
robust: venv
	LQR_ROBUST_FULL=1 $(PY) -m pytest -p no:cacheprovider tests/test_robustness.py

test-notebooks: venv
	$(ONE_THREAD) $(PY) -m pytest -p no:cacheprovider $(XDIST_FLAGS) $(NBVAL_FLAGS) book/

# The rounding fuzz (lqrlib/fuzz.py): LQRLIB_FUZZ_SEED moves every system's data
# and every drawn start by a few ulps, as another CPU, BLAS or thread count would
# move the results; the notebook kernels inherit it. A claim that fails under it
# held by luck of rounding. .ci/run runs the notebooks under CI_FUZZ_SEED (7).
FUZZ_SEEDS ?= 1 2 3
fuzz: venv
	@set -e; for s in $(FUZZ_SEEDS); do \
	  echo "=== rounding fuzz, LQRLIB_FUZZ_SEED=$$s"; \
	  LQRLIB_FUZZ_SEED=$$s $(MAKE) --no-print-directory test-lib test-notebooks; \
	done

# The HTML is rebuilt (every notebook re-executed) only when something it is
# made from changed: the chapters, the library they import, or the config.
BOOK_HTML    := _build/html/index.html
BOOK_SOURCES := $(wildcard book/*.ipynb book/*.md book/*.py book/_static/* book/_ext/*.py) $(wildcard lqrlib/*.py lqrlib/*/*.py lqrlib/data/*) \
                _config.yml _toc.yml references.bib

book: $(BOOK_HTML)
	@echo "The book: file://$(CURDIR)/$(BOOK_HTML)"

# A failure prints which notebook and cell failed and where its traceback is
# (book/_ext/report_failures.py reads the log); the full log is _build/book.log.
$(BOOK_HTML): $(STAMP) $(BOOK_SOURCES)
	@mkdir -p _build && rm -rf _build/html/reports
	@set -o pipefail; $(ONE_THREAD) $(PY) book/_ext/parallel_build.py $(BOOK_JOBS) build . $(JB_FLAGS) 2>&1 | tee _build/book.log \
	  || { $(PY) book/_ext/report_failures.py _build/book.log; rm -f $@; exit 1; }
	@touch $@

# The whole book as one PDF. The singlehtml builder reads the doctrees that
# `make book` left in _build/.doctrees (same config, no --all: no notebook is
# read or executed again), book/_ext/print_pdf.py prints the page in headless
# Chromium (MathJax typeset, SVG figures stay vector, print rules of book.css).
BOOK_PDF := _build/pdf/book.pdf

pdf: $(BOOK_PDF)
	@echo "The book as a PDF: $(CURDIR)/$(BOOK_PDF)"

$(BOOK_PDF): $(BOOK_HTML)
	@set -o pipefail; $(ONE_THREAD) $(PY) book/_ext/parallel_build.py 1 build . --builder singlehtml -W --keep-going \
	  2>&1 | tee _build/pdf.log
	@grep -q "0 added, 0 changed, 0 removed" _build/pdf.log || echo "note: the singlehtml build re-read documents"
	$(PY) book/_ext/print_pdf.py _build/singlehtml/book/index.html $@

# The PDF's checks: page count, every chapter title, no raw TeX, every page renders.
check-pdf: pdf
	$(PY) -m pytest -p no:cacheprovider -rs tests/test_pdf.py

# Every chapter opened in JupyterLab (jupyterlab-myst), Run All, read in headless
# Chromium: no error, no raw MyST or glue, no visible plumbing, no open solution.
check-lab: venv
	$(ONE_THREAD) $(PY) -m pytest -p no:cacheprovider -rs -n 2 tests/test_lab.py

# Extra flags for `make lab`, e.g. make lab LAB_FLAGS=--no-browser
LAB_FLAGS ?=
LAB_ROOT  := $(if $(filter 0,$(shell id -u)),--allow-root,)

lab: venv
	$(VENV)/bin/jupyter lab $(LAB_ROOT) $(LAB_FLAGS) book/

clean:
	rm -rf _build .pytest_cache .hypothesis
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -exec rm -rf {} +
	find . -path ./$(VENV) -prune -o -name .ipynb_checkpoints -type d -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV) *.egg-info
