"""Hygiene test: every chapter follows the notation page (book/notation.md).

Scans the markdown and code cells of every notebook under book/ (without
executing them) and fails when a chapter uses a symbol that the notation page
reserves for something else, where that can be decided mechanically. Each rule
has a pattern for markdown (MyST text and math) and/or for code, the spelling
the notation page prescribes instead, and examples it must and must not match
(checked by `test_rules_catch_their_examples`, so a rule cannot silently stop
matching).

Decisions, documented on the notation page:
- `sigma0` may appear in code only as the keyword argument `sigma0=` of
  `systems.scalar` (the library's name for the scalar initial variance); the
  math is always $\\Sigma_0$.
- `\\kappa` is a condition number only; a subscripted pair (`\\kappa_{pq}`) or
  a Hadamard product with it is a kernel, which is $\\Omega$.
- `V` (and `W`) is a direction only; `V^{-1}`, `V^{-\\top}`, `V\\operatorname{diag}`,
  `cond(V)` and `V^\\top \\varepsilon_i` (likewise for `W`) are the tell-tale signs of an eigenvector
  matrix, which is $U$; a value function is $v_K$, never $V_K$ or $V(x)$.
- Issue 18's decisions: the commutation matrix is $\\Pi_{mn}$ (never $K_{mn}$ or $C_{mn}$; $C$ is an
  output matrix); $\\rho$ is only the spectral radius (no $\\rho_i$, $\\rho_K$); $E$ carries no
  subscripts $c$/$d$; a horizon is $\\tau$, and $T$ is the Stein operator with transposes; no
  $\\mathrm{D}X$; the Q-function is $Q_K(x, u)$; damping is $\\delta$, never $C$.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"
NOTATION = BOOK / "notation.md"
SKIP_PARTS = {"_build", ".ipynb_checkpoints", "jupyter_execute", ".jupyter_cache"}


@dataclass(frozen=True)
class Rule:
    name: str
    use_instead: str  # the spelling the notation page prescribes (must appear there)
    markdown: str | None = None  # regex applied to markdown cells
    code: str | None = None  # regex applied to code cells
    bad: tuple = field(default=())  # (cell_type, text) that must be flagged
    good: tuple = field(default=())  # (cell_type, text) that must pass


RULES = (
    Rule(
        "initial covariance spelled S_0",
        r"\Sigma_0",
        markdown=r"(?<![A-Za-z\\])S_\{?0\}?",
        code=r"\bS0\b",
        bad=(("markdown", r"covariance $S_0$"), ("markdown", r"$S_{0} = I$"), ("code", "S0 = lqr.Sigma0")),
        good=(("markdown", r"$\Sigma_0$ and $S_1$"), ("code", "lqr.Sigma0"), ("markdown", r"$\mathcal{S}_0$")),
    ),
    Rule(
        "initial covariance spelled sigma_0",
        r"\Sigma_0",
        markdown=r"\\sigma_\{?0\}?|\$\s*\\sigma0",
        code=r"\bsigma0\b(?!\s*=[^=])|\bsigma0\s*==",
        bad=(("markdown", r"$\sigma_0 = 1$"), ("code", "x = sigma0 * 2"), ("code", "print(sigma0)")),
        good=(("code", "systems.scalar(sigma0=2.0)"), ("markdown", r"$\sigma_w$, $\Sigma_0$"),
              ("markdown", "`systems.scalar(sigma0=...)`")),
    ),
    Rule(
        "commutation matrix spelled K_mn or C_mn",
        r"\Pi_{mn}",
        markdown=r"(?<![A-Za-z\\])[KC]_\{?(mn|nm|11|m\s*n|\(m,\s*n\))\}?(?![A-Za-z])",
        code=r"\b[KC]_(mn|nm)\b",
        bad=(("markdown", r"$K_{mn}$"), ("markdown", r"matrix $K_{11}$ is 1"), ("code", "K_mn = commutation(m, n)"),
             ("markdown", r"$C_{mn}\operatorname{vec}X$"), ("markdown", r"matrix $C_{11}$ is $1$"),
             ("code", "C_mn = commutation(m, n)")),
        good=(("markdown", r"$\Pi_{mn}$, $K_\star$, $K_{ij}$, $C x$"), ("code", "Pi = commutation(m, n)"),
              ("markdown", r"$\Pi_{11} = 1$ and $y = Cx$")),
    ),
    Rule(
        "K_s (a stiffness matrix) next to the gain K",
        r"\mathcal{S}",
        markdown=r"K_\{?s\}?(?![A-Za-z])",
        bad=(("markdown", r"$K_s q$"), ("markdown", r"$K_{s}\phi$")),
        good=(("markdown", r"$K_\star$ and $K_{\text{st}}$ ... $K^\star$"), ("markdown", r"$\mathcal{S} q$")),
    ),
    Rule(
        "kappa used as a Stein kernel",
        r"\Omega",
        markdown=r"\\kappa_\{?[a-z]{2}\}?|\\kappa\s*\\circ|\\circ\s*\\kappa",
        bad=(("markdown", r"$\kappa_{pq} = 1/(1 - \gamma\lambda_p\lambda_q)$"), ("markdown", r"$\kappa\circ X$")),
        good=(("markdown", r"$\kappa(H) = 10^3$, $\kappa = \mu_1/\mu_2$"), ("markdown", r"$\Omega\circ X$")),
    ),
    Rule(
        "V or W (directions) used as an eigenvector matrix",
        r"U \operatorname{diag}(\lambda) U^{-1}",
        markdown=r"(?<![A-Za-z\\])[VW]\s*\^\{?-(1|\\top)|(?<![A-Za-z\\])[VW]\s*\\operatorname\{diag\}|cond\}?\$?\s*\(\s*[VW]\s*\)"
        r"|(?<![A-Za-z\\])[VW]\s*\^\{?\\top\}?\s*\\(var)?epsilon",
        bad=(("markdown", r"$A_K = V\operatorname{diag}(\lambda)V^{-1}$"), ("markdown", r"$X = V^{-\top} Y$"),
             ("markdown", r"$\operatorname{cond}(V)$"), ("markdown", r"$A = W \operatorname{diag}(\lambda) W^{-1}$"),
             ("markdown", r"$\operatorname{cond}(W)$"),
             ("markdown", r"and $\rho_i = V^\top\varepsilon_i$, so"), ("markdown", r"$V^{\top} \epsilon_i$")),
        good=(("markdown", r"direction $V$, $V^\top E$, $U^{-1}$"), ("markdown", r"$\operatorname{cond}(U)$"),
              ("markdown", r"directions $V$ and $W$, $\langle V, W\rangle$"),
              ("markdown", r"$z_i = U^\top\varepsilon_i$")),
    ),
    Rule(
        "V used as a value function",
        r"v_K(x)",
        markdown=r"(?<![A-Za-z\\])V_\{?(K|\\theta|\\pi|K')\}?(?![A-Za-z])|(?<![A-Za-z\\])V\s*\(\s*x",
        bad=(("markdown", r"the value function $V_K(x) = x^\top P x$"), ("markdown", r"$V(x_t)$")),
        good=(("markdown", r"$v_K(x) = x^\top P x$ and a direction $V$"), ("markdown", r"$\langle V, W\rangle$")),
    ),
    Rule(
        "rho with a subscript (rho is only the spectral radius)",
        r"\mu_K",
        markdown=r"\\rho_\{?[A-Za-z\\]",
        bad=(("markdown", r"$\rho_i = U^\top\varepsilon_i$"), ("markdown", r"distribution $\rho_\theta$"),
             ("markdown", r"$\mathbb{E}_{\rho_K}$")),
        good=(("markdown", r"$\rho(\sqrt\gamma A_K) < 1$, $\mu_K$, $z_i$"), ("markdown", r"$\rho(A)^2$")),
    ),
    Rule(
        "the residual letter E with a subscript c or d",
        r"RK - \gamma B^\top P A_K",
        markdown=r"(?<![A-Za-z\\])E_\{?[cd]\}?(?![A-Za-z])",
        code=r"\bE_[cd]\b",
        bad=(("markdown", r"input maps $E_c$ and $E_d$"), ("markdown", r"$E_{d} = \Phi^{-1}$"),
             ("code", "E_d = expm(A_c)")),
        good=(("markdown", r"$E$, $E^\star$, $E_{ij}$, $B_d$"), ("code", "E = pt.E; B_d = 1")),
    ),
    Rule(
        "T used for a horizon",
        r"\tau",
        markdown=(r"(?<![A-Za-z\\])T\s*=\s*\d+\s*\$?\s*(time\s+)?steps|horizon\s+(of\s+)?\$T\b|horizon\s+\$T\s*=|"
                  r"\\sum_\{t\s*=\s*0\}\^\{?T"),
        bad=(("markdown", r"rollouts of $T = 10$ steps"), ("markdown", r"a horizon $T$"),
             ("markdown", r"$\sum_{t=0}^{T-1} c_t$"), ("markdown", r"with horizon $T = 12$")),
        good=(("markdown", r"rollouts of $\tau = 10$ steps"),
              ("markdown", r"$T^{-1}$ and $T = I_{n^2} - \gamma A_K^\top \otimes A_K^\top$"),
              ("markdown", r"$\sum_{t=0}^{\tau-1} c_t$")),
    ),
    Rule(
        "Stein operator T without its transposes",
        r"I_{n^2} - \gamma A_K^\top \otimes A_K^\top",
        markdown=r"(?<![A-Za-z\\])T\s*=\s*I[^=$]*?A_K\s*\\otimes\s*A_K(?!\s*\^)",
        bad=(("markdown", r"$T = I - \gamma A_K \otimes A_K$"),
             ("markdown", r"$T = I_{n^2} - \gamma\,(A_K \otimes A_K)$")),
        good=(("markdown", r"$T = I_{n^2} - \gamma\left(A_K^\top \otimes A_K^\top\right)$"),
              ("markdown", r"$\operatorname{vec}(A_K\Sigma A_K^\top) = (A_K \otimes A_K)\operatorname{vec}\Sigma$")),
    ),
    Rule(
        "directional derivative written D X (D is only the gain difference)",
        r"dX[\Delta]",
        markdown=r"\\mathrm\{D\}\s*[A-Za-z\\]|\\operatorname\{D\}",
        bad=(("markdown", r"$\mathrm{D}P[\Delta]$"), ("markdown", r"$\operatorname{D}\Sigma$")),
        good=(("markdown", r"$dP[\Delta]$ and $D = K' - K$"), ("markdown", r"$\mathrm{d}a_k/\mathrm{d}k$")),
    ),
    Rule(
        "Q-function without its policy",
        r"Q_K(x, u)",
        markdown=r"(?<![A-Za-z\\_^])Q\s*\(\s*x\s*,\s*u\s*\)",
        bad=(("markdown", r"the Q-function $Q(x, u)$"), ("markdown", r"$Q(x,u) = c(x, u) + \dots$")),
        good=(("markdown", r"$Q_K(x, u)$, $Q^\star(x, u)$ and the weight $Q$"), ("markdown", r"$Q_\theta(x, u)$")),
    ),
    Rule(
        "C used as a damping matrix",
        r"\delta",
        markdown=r"damping\s+(matrix\s+)?\$C\b|(?<![A-Za-z\\])C\s*\\dot\s*\{?q",
        bad=(("markdown", r"the damping matrix $C$"), ("markdown", r"$M\ddot q + C\dot q + \mathcal{S} q = 0$")),
        good=(("markdown", r"the output matrix $C$, $y = Cx$"), ("markdown", r"damping $\delta$, $\mathcal{D}\dot q$")),
    ),
    Rule(
        "residual written with the paper's letter S",
        r"RK - \gamma B^\top P A_K",
        markdown=r"(?<![A-Za-z\\])S\s*=\s*R\s*K|(?<![A-Za-z\\])S\^\\top\s*\\otimes",
        bad=(("markdown", r"$S = RK - \gamma B^\top P A_K$"), ("markdown", r"$(S^\top\otimes I_n)$")),
        good=(("markdown", r"the paper calls it $S$"), ("markdown", r"$(E^\top\otimes I_n)$")),
    ),
)


def _notebooks() -> list[Path]:
    return sorted(
        p for p in BOOK.rglob("*.ipynb") if not SKIP_PARTS.intersection(p.relative_to(ROOT).parts)
    )


def _violations(cell_type: str, text: str, rules=RULES) -> list[tuple[str, str]]:
    found = []
    for rule in rules:
        pattern = rule.markdown if cell_type == "markdown" else rule.code
        if pattern is None:
            continue
        for line in text.splitlines():
            if re.search(pattern, line):
                found.append((rule.name, line.strip()))
    return found


NOTEBOOKS = _notebooks()


def test_there_are_notebooks():
    assert NOTEBOOKS


@pytest.mark.parametrize("rule", RULES, ids=[r.name for r in RULES])
def test_rules_catch_their_examples(rule):
    assert rule.bad and rule.good, rule.name
    for cell_type, text in rule.bad:
        assert _violations(cell_type, text, [rule]), (rule.name, "missed", text)
    for cell_type, text in rule.good:
        assert not _violations(cell_type, text, [rule]), (rule.name, "false positive", text)


def test_notation_page_is_a_table_with_every_prescribed_symbol():
    page = NOTATION.read_text(encoding="utf-8")
    assert "| symbol |" in page and "| shape |" in page, "the notation page must be a table"
    for rule in RULES:
        assert rule.use_instead in page, (rule.name, rule.use_instead)
    for code_name in ("Sigma0", "Sigma_w", "Sigma_eff", "Acl", "K_star", "commutation"):
        assert f"`{code_name}" in page, code_name


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[str(p.relative_to(ROOT)) for p in NOTEBOOKS])
def test_chapter_follows_the_notation(path):
    nb = nbformat.read(path, as_version=4)
    problems = []
    for index, cell in enumerate(nb.cells):
        if cell.cell_type not in ("markdown", "code"):
            continue
        for name, line in _violations(cell.cell_type, cell.source):
            problems.append(f"cell {index} ({cell.cell_type}): {name}: {line[:120]}")
    assert not problems, f"{path.relative_to(ROOT)} breaks book/notation.md:\n" + "\n".join(problems)


# -- the API pages: docstrings of the modules book/api.md renders ----------------

DOCSTRING_RULES = {
    "initial covariance spelled S0 (use Sigma0)": r"\bS0\b",
    "commutation matrix spelled K_mn (use Pi_mn)": r"\bK_mn\b",
}


def _api_modules():
    text = (BOOK / "api.md").read_text(encoding="utf-8")
    return re.findall(r"^\.\. automodule:: (\S+)", text, re.M)


def _docstrings(module):
    import inspect

    seen = set()
    out = [(module.__name__, inspect.getdoc(module) or "")]
    for name, obj in vars(module).items():
        if getattr(obj, "__module__", None) != module.__name__ or id(obj) in seen:
            continue
        seen.add(id(obj))
        out.append((f"{module.__name__}.{name}", inspect.getdoc(obj) or ""))
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                target = member.fget if isinstance(member, property) else getattr(member, "func", member)
                out.append((f"{module.__name__}.{name}.{attr}", inspect.getdoc(target) or ""))
    return out


@pytest.mark.parametrize("modname", _api_modules())
def test_api_docstrings_follow_the_notation_page(modname):
    import importlib
    import inspect

    module = importlib.import_module(modname)
    bad = []
    for where, doc in _docstrings(module):
        for rule, pattern in DOCSTRING_RULES.items():
            if re.search(pattern, doc):
                bad.append(f"{where}: {rule}")
    # in the modules of the paper's formulas the residual is E, never a parameter named S
    formulas = modname in ("lqrlib.kronecker", "lqrlib.structured", "lqrlib.lqr", "lqrlib.backends")
    for name, obj in vars(module).items() if formulas else ():
        if inspect.isfunction(obj) and obj.__module__ == modname and "S" in inspect.signature(obj).parameters:
            bad.append(f"{modname}.{name}: parameter S (the residual is E)")
    assert not bad, bad


def test_docstring_rules_catch_their_examples():
    assert re.search(DOCSTRING_RULES["initial covariance spelled S0 (use Sigma0)"], "tr(P S0)")
    assert not re.search(DOCSTRING_RULES["initial covariance spelled S0 (use Sigma0)"], "tr(P Sigma0)")
    assert re.search(DOCSTRING_RULES["commutation matrix spelled K_mn (use Pi_mn)"], "(S' kron I) K_mn")
