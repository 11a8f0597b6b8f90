"""The book's look: figure style and number formatting for the chapters.

This is scaffolding of the *book*, not part of ``lqrlib``'s API. A chapter's
setup cell (tagged ``remove-cell``) does::

    import bookstyle
    bookstyle.use()

and then draws with ``bookstyle.subplots`` (or plain ``plt.subplots`` with one
of the ``FIGSIZE`` entries), labels curves with ``bookstyle.label(rule)`` and
formats numbers for prose and tables with ``sig``, ``sci`` and ``agreement``.

Figures
-------
``use()`` makes the inline backend emit SVG with its text kept as text
(``svg.fonttype = "none"``): crisp at any zoom and on HiDPI screens, and
``tests/test_html.py`` can read each text element's size. Sizes are chosen so
that the figure is shown at its natural size (never shrunk) in the 672-px text
column at 1280 px, and shrunk to ~0.76 of it on a 390-px phone:

* figure text is 11.5-12 pt, i.e. 15.3-16 px at 1280 px, and mathtext's sub-
  and superscripts 0.7 of that; the test requires every text element of every
  figure to be at least 9 px on screen at 1280 and at 390 px, and on the 390-px
  phone every sub- and superscript too at least 8 px (the 4.8-in figure is
  shown 358 px wide there: book.css gives figures the whole column). A size
  set by hand (``fontsize=8``) must keep to these;
* one panel: ``FIGSIZE["one"]`` = 4.8 x 3.0 in (461 x 288 px);
* two panels: stack them (``FIGSIZE["stacked"]``, 4.8 x 5.4 in) rather than
  putting them side by side; ``FIGSIZE["side"]`` (4.8 x 2.6 in, two narrow
  panels) fits only simple panels with few tick labels. A 6-7 in wide figure
  is shrunk to ~0.5 on a phone and its text falls under 9 px there.

Number formatting
-----------------
``sig(x, 3)`` -> ``"0.00123"`` / ``"1.23e-9"``; ``sci(x, 2)`` -> ``"1.2e-9"``.
The book writes numbers in prose, tables and outputs as plain text with
``e`` notation below 1e-4 and at or above 1e6 (``1.2e-9``), never as Python
reprs and never with 17 digits. In prose, glue the float and format it in the
role (``{glue:text}`name:.3g```); these helpers are for strings built in code
(table cells, printed summaries, glued strings).

Numbers in the prose, in the book and in JupyterLab
---------------------------------------------------
``glue(name, value)`` is ``myst_nb.glue`` (the book's ``{glue:text}`` role
reads it) and also keeps the value in ``glued``, so that a chapter's prose can
say ``{eval}`glued["name:.3g"]``` instead: MyST-NB's inline execution
(``execute_notebooks: inline``) and jupyterlab-myst both evaluate that
expression in the notebook's kernel, so the number shows on the page and in
the notebook a reader runs (JupyterLab has no glue). ``glued["name:spec"]``
formats as ``{glue:text}`name:spec``` does (the last character of ``spec``
picks int, float or str, as in MyST-NB) and returns text whose repr has no
quotes. ``book/_ext/glue_to_eval.py`` converts a chapter.
"""

from __future__ import annotations

import math
from numbers import Real

__all__ = [
    "COLORS",
    "FIGSIZE",
    "LABELS",
    "RC",
    "agreement",
    "glue",
    "glued",
    "label",
    "sci",
    "sig",
    "subplots",
    "use",
]

#: Okabe & Ito's colour-blind-safe palette (yellow last: weak on white).
COLORS = (
    "#0072B2",  # blue
    "#D55E00",  # vermillion
    "#009E73",  # bluish green
    "#CC79A7",  # reddish purple
    "#E69F00",  # orange
    "#56B4E9",  # sky blue
    "#000000",  # black
    "#F0E442",  # yellow
)

#: Figure sizes in inches (1 in = 96 CSS px in the built HTML).
FIGSIZE = {
    "one": (4.8, 3.0),      # a single panel
    "stacked": (4.8, 5.4),  # two panels, one above the other (sharex welcome)
    "side": (4.8, 2.6),     # two simple panels side by side
}

#: Display names for lqrlib's rule identifiers (legends, tables, prose).
LABELS = {
    "gradient": "policy gradient",
    "natural": "natural gradient",
    "gauss_newton": "Gauss\u2013Newton",
    "newton": "exact Newton",
    "newton_cg": "Newton\u2013CG",
}

#: The rcParams ``use()`` sets.
RC = {
    "figure.figsize": FIGSIZE["one"],
    "figure.dpi": 96,               # 1 in = 96 px, as the browser shows SVG
    "figure.constrained_layout.use": True,
    "savefig.dpi": 192,             # only used if a chapter asks for PNG: 2x
    "svg.fonttype": "none",         # text stays text in the SVG
    "font.family": "sans-serif",
    "font.sans-serif": ["DejaVu Sans", "Helvetica", "Arial", "sans-serif"],
    "mathtext.fontset": "dejavusans",  # math labels use the same font
    # 11.5 pt everywhere: mathtext draws sub- and superscripts (tick exponents,
    # label subscripts) at 0.7 of it, 8.05 pt, which a 390-px phone shows at
    # >= 8 px (the 4.8-in figure fills the 358-px column); 15 px at 1280 px.
    "font.size": 11.5,
    "axes.titlesize": 12,
    "axes.labelsize": 11.5,
    "xtick.labelsize": 11.5,
    "ytick.labelsize": 11.5,
    "legend.fontsize": 11.5,
    "legend.frameon": False,
    "axes.prop_cycle": None,        # set in use() (needs cycler)
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.8,
    "lines.markersize": 5,
    "image.cmap": "viridis",
}


def use(formats=("svg",)):
    """Set the book's matplotlib style and the inline figure format.

    Call once, in the chapter's setup cell, after importing matplotlib.

    Parameters
    ----------
    formats : tuple of str, optional
        Formats the inline backend emits, ``("svg",)`` by default. Pass
        ``("png",)`` only for figures with very many elements (PNG is then
        saved at 2x, ``savefig.dpi = 192``, so it stays sharp on HiDPI).
    """
    import matplotlib as mpl
    import matplotlib.pyplot as plt  # noqa: F401  (activates the backend first)
    from cycler import cycler

    rc = dict(RC)
    rc["axes.prop_cycle"] = cycler(color=list(COLORS))
    mpl.rcParams.update(rc)
    try:
        from IPython import get_ipython
        from matplotlib_inline.backend_inline import set_matplotlib_formats
    except ImportError:  # not in IPython: nothing to configure
        return
    if get_ipython() is not None:
        set_matplotlib_formats(*formats)


def subplots(nrows=1, ncols=1, *, layout=None, **kwargs):
    """``plt.subplots`` with the book's figure size for that layout.

    Parameters
    ----------
    nrows, ncols : int
        Panels. ``(1, 1)`` -> ``FIGSIZE["one"]``; ``(2, 1)`` ->
        ``FIGSIZE["stacked"]``; ``(1, 2)`` -> ``FIGSIZE["side"]``; larger
        grids get 4.8 in width and 2.7 in per row.
    layout : str, optional
        Key of ``FIGSIZE`` to use instead of the automatic choice.
    **kwargs
        Passed to ``plt.subplots`` (``sharex=True`` etc.); ``figsize`` wins.
    """
    import matplotlib.pyplot as plt

    if layout is not None:
        size = FIGSIZE[layout]
    elif (nrows, ncols) == (1, 1):
        size = FIGSIZE["one"]
    elif (nrows, ncols) == (2, 1):
        size = FIGSIZE["stacked"]
    elif (nrows, ncols) == (1, 2):
        size = FIGSIZE["side"]
    else:
        size = (4.8, 2.7 * nrows)
    kwargs.setdefault("figsize", size)
    return plt.subplots(nrows, ncols, **kwargs)


def label(name):
    """Display name of a rule identifier for legends and tables.

    ``label("gauss_newton") == "Gauss–Newton"``. A name not in ``LABELS`` is
    returned as is, unless it looks like an identifier (has ``_``).

    Raises
    ------
    ValueError
        If ``name`` is not in ``LABELS`` and contains an underscore.
    """
    if name in LABELS:
        return LABELS[name]
    if "_" in str(name):
        raise ValueError(f"no display name for {name!r}: add it to bookstyle.LABELS")
    return str(name)


def _check_real(x, what):
    if isinstance(x, bool) or not isinstance(x, Real):
        try:  # numpy / torch scalars
            x = float(x)
        except (TypeError, ValueError):
            raise TypeError(f"{what} must be a real number, got {type(x).__name__}") from None
    x = float(x)
    if math.isnan(x):
        raise ValueError(f"{what} is NaN: do not print it, fix or drop the row")
    return x


def _check_digits(digits):
    if isinstance(digits, bool) or not isinstance(digits, int) or digits < 1:
        raise ValueError(f"digits must be a positive int, got {digits!r}")


def _special(x):
    """``"0"``, ``"inf"`` or ``"-inf"`` for the values no format needs digits for."""
    if x == 0:
        return "0"
    return "inf" if x > 0 else "-inf"


def sci(x, digits=2):
    """``x`` in e-notation with ``digits`` significant digits: ``"1.2e-9"``.

    The exponent has no ``+`` and no leading zeros (``"3.4e6"``, ``"-5e-12"``).
    Zero is ``"0"``; infinities are ``"inf"``/``"-inf"``.

    Raises
    ------
    ValueError
        If ``x`` is NaN or ``digits`` is not a positive int.
    """
    x = _check_real(x, "x")
    _check_digits(digits)
    if x == 0 or math.isinf(x):
        return _special(x)
    mant, exp = f"{x:.{digits - 1}e}".split("e")
    return f"{mant}e{int(exp)}"


def sig(x, digits=3):
    """``x`` with ``digits`` significant digits, for people.

    Plain decimals for 1e-4 <= |x| < 1e6 (``"0.00123"``, ``"3.14"``,
    ``"12300"``), e-notation otherwise (``sci``). Trailing zeros are dropped
    (``sig(2.0) == "2"``).

    Raises
    ------
    ValueError
        If ``x`` is NaN or ``digits`` is not a positive int.
    """
    x = _check_real(x, "x")
    _check_digits(digits)
    if x == 0 or math.isinf(x):
        return _special(x)
    rounded = float(f"{x:.{digits - 1}e}")
    if not 1e-4 <= abs(rounded) < 1e6:
        return sci(x, digits)
    exp = math.floor(math.log10(abs(rounded)))
    decimals = max(0, digits - 1 - exp)
    text = f"{rounded:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return text


def agreement(err, floor=1e-15, digits=2):
    """Say how closely two computations agree, for prose and outputs.

    ``agreement(0.0) == "agree to rounding (< 1e-15)"``;
    ``agreement(3.2e-11) == "agree to 3.2e-11"``.

    Parameters
    ----------
    err : float
        A non-negative difference (absolute or relative).
    floor : float, optional
        Differences below it are reported as rounding.
    digits : int, optional
        Significant digits of a reported difference.

    Raises
    ------
    ValueError
        If ``err`` is negative or NaN, or ``floor`` is not positive.
    """
    err = _check_real(err, "err")
    floor = _check_real(floor, "floor")
    if err < 0:
        raise ValueError(f"err must be >= 0 (a size of a difference), got {err!r}")
    if not floor > 0:
        raise ValueError(f"floor must be > 0, got {floor!r}")
    if err < floor:
        return f"agree to rounding (< {sci(floor, 1)})"
    return f"agree to {sci(err, digits)}"


class Text(str):
    """A ``str`` shown without quotes (its repr is itself): what ``{eval}`` puts in the prose."""

    def __repr__(self):
        return str(self)

    def _repr_pretty_(self, p, cycle):
        p.text(str(self))


def format_glued(value, spec=""):
    """``value`` formatted as MyST-NB's ``{glue:text}`name:spec``` formats it.

    ``spec`` is a format spec; its last character converts the value first
    (``d``, ``x``... to int, ``e``, ``f``, ``g``, ``%``... to float, ``s`` to str),
    and an empty spec gives ``str(value)``.
    """
    if spec == "":
        return str(value)
    kind = spec[-1]
    if kind == "s":
        value = str(value)
    elif kind in "bcdoxX":
        value = int(value)
    elif kind in "eEfFgGn%":
        value = float(value)
    return format(value, spec)


class Glued(dict):
    """The values ``glue`` kept, by name; ``glued["name:.3g"]`` is the formatted ``Text``."""

    def __getitem__(self, key):
        name, _, spec = str(key).partition(":")
        if not dict.__contains__(self, name):
            raise KeyError(f"nothing glued as {name!r} yet (glue it in a cell above the text)")
        return Text(format_glued(dict.__getitem__(self, name), spec))


#: Every value glued in this kernel, for ``{eval}`glued["name:spec"]```.
glued = Glued()


def glue(name, value, display=False):
    """``myst_nb.glue(name, value, display)``, and keep ``value`` in ``glued``.

    Values must be Python ``float``/``int``/``str`` (not numpy scalars), as
    the book's convention says; outside a kernel (no MyST-NB) only ``glued``
    is set.
    """
    dict.__setitem__(glued, str(name), value)
    try:
        from myst_nb import glue as myst_glue
    except ImportError:
        return None
    return myst_glue(name, value, display=display)
