"""The book's number formats and display names (book/bookstyle.py).

Properties, not sample strings: a formatted number parses back to the value
rounded to the requested digits, and no format produces what the HTML test
rejects (``+`` exponents, leading zeros, 13-digit floats, ``nan``).
"""

import math
import re

import pytest
from hypothesis import given, strategies as st

import bookstyle

finite = st.floats(allow_nan=False, allow_infinity=False, width=64).filter(lambda x: x == 0 or 1e-300 < abs(x) < 1e300)


@given(finite, st.integers(1, 6))
def test_sci_round_trips_to_its_digits(x, digits):
    text = bookstyle.sci(x, digits)
    assert "+" not in text and not re.search(r"e-?0\d", text)
    if x != 0:
        assert float(text) == pytest.approx(x, rel=0.51 * 10.0 ** (1 - digits))


@given(finite, st.integers(1, 6))
def test_sig_round_trips_and_stays_short(x, digits):
    text = bookstyle.sig(x, digits)
    if x != 0:
        assert float(text) == pytest.approx(x, rel=0.51 * 10.0 ** (1 - digits))
    # never more significant digits than asked (the HTML test rejects long floats)
    mantissa = text.split("e")[0].lstrip("-").replace(".", "").lstrip("0")
    assert len(mantissa.rstrip("0") or "0") <= digits


@pytest.mark.parametrize("fmt", [bookstyle.sig, bookstyle.sci])
def test_formats_refuse_nan(fmt):
    with pytest.raises(ValueError, match="NaN"):
        fmt(math.nan)


@pytest.mark.parametrize("fmt", [bookstyle.sig, bookstyle.sci])
def test_formats_of_special_values(fmt):
    assert fmt(0.0) == "0"
    assert fmt(math.inf) == "inf" and fmt(-math.inf) == "-inf"


def test_agreement_says_rounding_only_below_the_floor():
    assert "rounding" in bookstyle.agreement(1e-17)
    assert "rounding" not in bookstyle.agreement(3.2e-11)
    assert "3.2e-11" in bookstyle.agreement(3.2e-11)


def test_labels_are_display_names():
    for rule, name in bookstyle.LABELS.items():
        assert bookstyle.label(rule) == name and "_" not in name
    with pytest.raises(ValueError, match="newton_xyz"):
        bookstyle.label("newton_xyz")


@given(st.one_of(finite, st.integers(-10**6, 10**6), st.text(alphabet="abc xyz<>.-", max_size=12)),
       st.sampled_from(["", ".1e", ".3g", ".2f", ".0f", ".4g", ".0e", "s"]))
def test_glued_formats_as_glue_text_does(value, spec):
    # {eval}`glued["name:spec"]` (JupyterLab and MyST-NB inline) must read as {glue:text}`name:spec`
    from myst_nb.core.variables import format_plain_text

    if isinstance(value, str) and spec not in ("", "s"):
        return  # glue:text cannot format text as a number either
    bookstyle.glue("x", value)
    got = bookstyle.glued["x:" + spec] if spec else bookstyle.glued["x"]
    assert got == format_plain_text(repr(value), spec)
    assert repr(got) == str(got)  # shown without quotes
    with pytest.raises(KeyError, match="nothing glued"):
        bookstyle.glued["never_glued:.2f"]
