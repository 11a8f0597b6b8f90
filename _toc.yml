# Table of contents (sphinx-external-toc, jb-book format).
# Every notebook under book/ must be listed here (tests/test_notebooks.py checks).
format: jb-book
root: book/index
parts:
  - caption: Foundations
    numbered: true
    chapters:
      - file: book/lqr
      - file: book/gradient
      - file: book/gauss_newton
      - file: book/scalar
      - file: book/hessian
  - caption: Reproductions
    numbered: true
    chapters:
      - file: book/pendulum
      - file: book/building
      - file: book/scaling
  - caption: Beyond the paper
    numbered: true
    chapters:
      - file: book/sampling
      - file: book/beyond_state_feedback
      - file: book/structured_at_scale
      - file: book/accuracy
  - caption: Appendix
    numbered: true
    chapters:
      - file: book/reproducing
  - caption: Reference
    chapters:
      - file: book/notation
      - file: book/api
      - file: book/bibliography
