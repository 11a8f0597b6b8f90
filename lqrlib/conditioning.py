"""First-order error estimates of the derivative quantities, and the literal path's condition.

The accuracy contract itself is stated once, in :class:`lqrlib.IllConditionedWarning`;
this module supplies the estimates that decide the warning for everything
computed *from* the two Stein solves: the residual ``E`` (and so the natural
and Gauss-Newton directions), the gradient, the Hessian and its products.

Why the Stein condition alone is not enough
-------------------------------------------
The Stein solves for ``P`` and ``Sigma`` carry errors ``dP`` and ``dSigma``
of relative size about ``cond * eps``, but *not in every direction alike*:
a rounding residual ``r`` with ``-|r| I <= r <= |r| I`` is mapped by the
positive operator ``T_adj^{-1}`` into ``-|r| W_a <= dP <= |r| W_a`` with
``W_a = T_adj^{-1}(I)`` (and ``W_f = T^{-1}(I)`` for ``Sigma``). A slow mode
of the closed loop that ``Q`` does not see (case 1 of issue 16) has ``P v = 0``
but ``W_a`` of size ``1 / (1 - rho^2)`` along ``v``: the error of ``P`` lands
exactly where ``Sigma`` is large, and ``E Sigma`` has an error of order
``cond^2 eps`` relative to its size. The estimates below bound each
first-order error term by these sandwiches, with the actual right-hand
sides:

* ``|B' dP X| <= |r| |W_a^{1/2} B|_2 |W_a^{1/2} X|_2``;
* ``|E dSigma| <= |r'| |E W_f E'|_2^{1/2} |W_f|_2^{1/2}``;
* the directional solves of ``Lambda`` inherit the error of ``E`` and
  amplify it once more (``|T^{-1}(B V X' + X V' B')| <= 2 |V|
  (|T^{-1}(B B')| |T^{-1}(X X')|)^{1/2}``),

each relative to the size of the terms that cancel in the quantity (see
:func:`scales`). :func:`check` decides in three tiers, each an upper bound
of the next, and stops at the first that rules a warning out: the free
sandwich on four norms (``|P|``, ``|E|``, ``|K|``, ``|Sigma|``; enough for
well-scaled problems), the same sandwich on two ``n^3`` products, and four
extra Stein solves with the powers (or Schur factors) already computed.

The literal path (:mod:`lqrlib.kronecker`) solves with an LU of the
``n^2 x n^2`` operator; :func:`kronecker_solve` adds the condition estimate
``|T^{-1}(I)|`` (one more solve with the same factors) and warns like the
structured path.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch

from .errors import IllConditionedWarning, NotStabilizingError
from .linalg import ERROR_FACTOR, WARN_RTOL, SteinSolver, _user_stacklevel, unvec, warn_rtol

__all__ = [
    "ENABLED",
    "ESTIMATE_FACTOR",
    "check",
    "check_optimal_gain",
    "check_hvp",
    "estimates",
    "gain_forward_error",
    "kronecker_solve",
    "weight_floors",
    "scales",
]

#: Switch for the derivative estimates (bench/estimates.py times the library with it off).
ENABLED = True

#: Safety factor on the first-order bounds: it covers the rounding of the
#: solves themselves (a backward error of a few ``eps`` per doubling step),
#: as :data:`lqrlib.linalg.ERROR_FACTOR` does for P and Sigma.
ESTIMATE_FACTOR = 20.0


def _n2(X):
    return float(torch.linalg.matrix_norm(X.detach(), 2)) if X.numel() else 0.0


def _root_top(X):
    """``|X|_2^{1/2}`` for a (numerically) PSD ``X``: ``|W^{1/2} Y|_2`` when ``X = Y' W Y``."""
    X = X.detach()
    return math.sqrt(max(float(torch.linalg.eigvalsh((X + X.mT) / 2)[-1]), 0.0))


def _plain_solve(pt, C, adjoint):
    """A Stein solve at ``pt`` that neither records a graph nor triggers the solver's own watch."""
    stein = pt.stein
    with torch.no_grad():
        if stein.powers is not None:
            X = C
            for F in stein.powers:
                X = X + (F.mT @ X @ F if adjoint else F @ X @ F.mT)
            return X
        return stein._factors.solve(C, adjoint)


_vn = torch.linalg.vector_norm


def _plain(X):
    """``X`` without its graph; detaching (which costs more than a small norm) only a tensor that has one."""
    return X.detach() if X.requires_grad else X


def _np64(t):
    if t.is_cpu and t.dtype is torch.float64:
        return _plain(t).numpy()  # no copy
    return t.detach().cpu().double().numpy()


def _norm(X):
    """``|X|_F`` as a float."""
    return _vn(_plain(X)).item()


def _floor(lo, hi, n, eps):
    """The smallest eigenvalue ``lo`` of an ``n x n`` PSD matrix, or 0 where it is zero up to rounding.

    ``hi`` is the largest; rounding is ``n eps max(|lo|, |hi|)``. A
    rounding-level eigenvalue is no bound: ``1 / lo`` would then be a number
    without meaning, and the bounds that divide by it would not hold.
    """
    return lo if lo > n * eps * max(abs(hi), abs(lo)) else 0.0


def _lmin(X, eps):
    """:func:`_floor` of a symmetric PSD numpy matrix ``X``."""
    lam = np.linalg.eigvalsh(X)
    return _floor(float(lam[0]), float(lam[-1]), X.shape[0], eps)


class _System:
    """The system's weights on the host and the constants the estimates use, computed once.

    ``q``, ``sm``, ``rmin`` are the smallest eigenvalues of Q, ``Sigma_eff``
    and R (0 where zero up to rounding); ``rtop = |R|_2``; ``nRF = |R|_F``; ``nA = |A|_F``; ``nB = |B|_F``;
    ``trQ``, ``trR`` the traces.
    """

    def __init__(self, lqr):
        self.key = (lqr.A, lqr.B, lqr.Q, lqr.R, lqr.Sigma0, lqr.Sigma_w, lqr.gamma)
        A, B = _np64(lqr.A), _np64(lqr.B)
        self.Q, self.R = _np64(lqr.Q), _np64(lqr.R)
        self.eps = _finfo(lqr.dtype)[0]
        r = np.linalg.eigvalsh(self.R)
        self.q = _lmin(self.Q, self.eps)
        self.sm = _lmin(_np64(lqr.Sigma_eff), self.eps)
        self.rmin, self.rtop = float(r[0]), float(r[-1])
        self.nRF = float(np.linalg.norm(self.R))
        self.nB, self.nA = float(np.linalg.norm(B)), float(np.linalg.norm(A))
        self.trQ, self.trR = float(np.trace(self.Q)), float(np.trace(self.R))
        with torch.no_grad():
            self.BBt = lqr.B @ lqr.B.mT


def _system(lqr):
    """The :class:`_System` of ``lqr``, cached on it while its tensors stay the same objects."""
    c = lqr.__dict__.get("_conditioning_system")
    if c is not None:
        k = c.key
        if (k[0] is lqr.A and k[1] is lqr.B and k[2] is lqr.Q and k[3] is lqr.R and k[4] is lqr.Sigma0
                and k[5] is lqr.Sigma_w and k[6] == lqr.gamma):
            return c
    c = lqr.__dict__["_conditioning_system"] = _System(lqr)
    return c


def _bounds(pt):
    """Tier 1: the data of :func:`_data` bounded by four norms, no product.

    Upper bounds (the plain keys) and lower bounds (``*_lo``) of every
    quantity :func:`_data` computes, from ``|P|``, ``|E|``, ``|K|`` and,
    once the point has it, ``|Sigma|`` (Frobenius norms), with constants of
    the system: ``tr X <= n^{1/2} |X|``; ``tr(B'PB) <= |P| |B|^2``;
    ``tr(Acl'P Acl) = (tr P - tr Q - <K, RK>) / gamma <= (tr P - tr Q) /
    gamma`` (Eq 8); ``|Acl| <= |A| + |B| |K|``; ``|B'P Acl| <= (tr(B'PB)
    tr(Acl'P Acl))^{1/2}``; ``tr(Sigma X'PX Sigma) <= |Sigma|^2
    tr(X'PX)``; ``|RK| + gamma |B'P Acl| >= max(lmin(R) |K|, |E|)``;
    ``Sigma >= Sigma_eff``; ``|G| >= |R|``. Each difference carries its own
    rounding. Without Sigma only the residual E is bounded.
    """
    pt.E  # noqa: B018 - computing E runs its own check, which fills the cache
    pd = pt.__dict__
    has_S = "Sigma" in pd
    d = pd.get("_conditioning_bounds")
    if d is not None and d["has_S"] == has_S:
        return d
    s, g, sy = pt.lqr, pt.lqr.gamma, _system(pt.lqr)
    n = s.n
    # one reduction each (measured: within the point's torch work, fewer and smaller
    # calls than stacking, a Gram matrix or a copy to numpy)
    nP, nE, nK = _norm(pt.P), _norm(pt.E), _norm(pt.K)
    eps, rn = _finfo(s.dtype)[0], math.sqrt(n)
    trP = rn * nP
    tBPB = nP * sy.nB**2
    tAPA = (max(trP - sy.trQ, 0.0) + n * eps * (trP + sy.trQ)) / g
    nBPA = math.sqrt(tBPB * tAPA)
    nA = sy.nA + sy.nB * nK
    sE_lo = max(sy.rmin * nK, nE)
    d = {
        "has_S": has_S, "cheap": True,
        "nP": nP, "nA": nA, "nE": nE, "nB": sy.nB, "tBPB": tBPB, "tAPA": tAPA,
        "sE": sy.rtop * nK + g * nBPA, "sE_lo": sE_lo, "nG": sy.nRF + g * tBPB, "nG_lo": sy.nRF,
    }
    if has_S:
        nS = _norm(pt.Sigma)
        d.update(nS=nS, trS=rn * nS, nAS=nA * nS, tASPAS=nS**2 * tAPA, tESE=nS * nE**2,
                 sgrad=2 * nS * (sy.rtop * nK + g * nBPA), sgrad_lo=2 * sy.sm * sE_lo)
    else:  # E only: Sigma's factors unbounded (its branch of each sandwich unused)
        inf = math.inf
        d.update(nS=inf, trS=inf, nAS=inf, tASPAS=inf, tESE=inf, sgrad=inf, sgrad_lo=0.0)
    pd["_conditioning_bounds"] = d
    return d


def _dot(X, Y):
    return torch.vdot(X.reshape(-1), Y.reshape(-1))


def _data(pt):
    """Tier 2: norms, traces and inner products shared by every estimate at ``pt``, computed once.

    Two ``n^3`` products (``Acl Sigma`` and ``P Acl Sigma``) and ``O(m n^2)``
    more. No more is needed: ``gamma B'P Acl = RK - E``, ``tr(B'PB) = <P,
    BB'>``, and Eq 8 gives ``Acl' P Acl = (P - Q - K'RK) / gamma``. Each
    scalar is one torch reduction (measured: within the point's torch work
    these cost less than a stacked Gram matrix or a copy to numpy). Computed
    values are their own bounds (``*_lo`` equal the plain keys).
    """
    d = pt.__dict__.get("_conditioning_data")
    if d is not None:
        return d
    pt.E  # noqa: B018 - computing E runs its own check, which fills the cache
    d = pt.__dict__.get("_conditioning_data")
    if d is not None:
        return d
    s, g, sy = pt.lqr, pt.lqr.gamma, _system(pt.lqr)
    P, S, E, Acl, K, G = (_plain(x) for x in (pt.P, pt.Sigma, pt.E, pt.Acl, pt.K, pt.G))
    RK = s.R @ K
    AS, ES, RKS = Acl @ S, E @ S, RK @ S
    nP, nS, nA, nAS, trP, trS, nE, nRK, nBPA, nRKS, nBPAS, nK, nG, pBB, kRK, tASPAS, tESE = (float(x) for x in (
        _vn(P), _vn(S), _vn(Acl), _vn(AS), P.trace(), S.trace(), _vn(E), _vn(RK),
        _vn(RK - E), _vn(RKS), _vn(RKS - ES), _vn(K), _vn(G),  # gamma |B'P Acl| = |RK - E|, and with Sigma
        _dot(P, sy.BBt), _dot(K, RK), _dot(P @ AS, AS), _dot(ES, E)))
    n, eps = s.n, _finfo(s.dtype)[0]
    rP = n * eps * nP  # rounding of inner products with P, per unit of the other factor
    sE, sgrad = nRK + nBPA, 2 * (nRKS + nBPAS)
    d = {
        "has_S": True, "cheap": False,
        "nP": nP, "nS": nS, "nG": nG, "nG_lo": nG, "nB": sy.nB, "nA": nA, "nE": nE, "nAS": nAS, "trS": trS,
        "sE": sE, "sE_lo": sE, "sgrad": sgrad, "sgrad_lo": sgrad,
        # traces of PSD forms, each plus a bound on its own rounding: computed with
        # cancellation they may come out small or negative, and then would bound nothing
        "tBPB": max(pBB, 0.0) + rP * sy.nB**2,
        "tAPA": (max(trP - sy.trQ - kRK, 0.0) + n * eps * (abs(trP) + sy.trQ + nK * nRK)) / g,
        "tASPAS": tASPAS + rP * nAS**2,  # tr(Sigma Acl' P Acl Sigma)
        "tESE": tESE + n * eps * nS * nE**2,  # <E Sigma, E>
    }
    pt.__dict__["_conditioning_data"] = d
    return d


def scales(pt):
    """Sizes of the terms that cancel, against which each quantity's error is measured.

    ``E = R K - gamma B' P Acl`` vanishes at K*, and so does the gradient
    ``2 E Sigma``; their accuracy is judged against ``|R K| + gamma |B' P Acl|``
    and ``2 (|R K Sigma| + gamma |B' P Acl Sigma|)``, not against their own
    vanishing size. The Hessian ``2 Sigma kron G + gamma Lambda`` is judged
    against ``2 |Sigma| |G| + gamma |Lambda|``. Frobenius norms throughout. For
    a quantity without cancellation (far from K*) each scale is within a small
    factor of the quantity's own norm.
    """
    d = _data(pt)
    return {"E": d["sE"], "grad": d["sgrad"], "hessian_gn": 2 * d["nS"] * d["nG"]}


def _quantities(pt, W, d):
    """The first-order absolute error bounds, with ``W`` the sandwich factors and ``d`` the data.

    ``W = (a, f, aB, aA, aAS, fE, fBAS)`` (:func:`_free_factors`, :func:`_exact_factors`).
    """
    g = pt.lqr.gamma
    eps = _finfo(pt.lqr.dtype)[0]
    a, f, aB, aA, aAS, fE, fBAS = W
    dP, dS = eps * d["nP"], eps * d["nS"]  # backward errors of the two solves
    dE = g * dP * aB * aA + eps * d["sE"]
    dgrad = 2 * g * dP * aB * aAS + 2 * dS * fE * math.sqrt(f) + eps * d["sgrad"]
    # Lambda V = -2 B' dP[V] Acl Sigma + (2/gamma) E dSigma[V], both linear in E: its
    # error from dE (the dominant, squared-condition term), per unit |V|, L and L'
    dlam = 4 * dE * (2 * aB * aAS + 2 * fBAS)
    dH_gn = 2 * dS * f * d["nG"] + 2 * d["nS"] * g * dP * aB**2
    # 0 * inf (a factor that vanishes times one that is not bounded) is not bounded either
    return tuple(math.inf if x != x else x for x in (dE, dgrad, dlam, dH_gn, max(a, f)))


def _times(c, x):
    """A bound ``c`` in ``[0, inf]`` times a computed PSD form ``x``: unbounded when ``c`` is, even for ``x = 0``."""
    return math.inf if c == math.inf else c * max(x, 0.0)


def _root(c1, x1, c2, x2):
    """``min(c1 x1, c2 x2)^{1/2}``, the smaller of a sandwich's two branches (each as :func:`_times`)."""
    return math.sqrt(min(_times(c1, x1), _times(c2, x2)))


def _free_factors(pt, d):
    """Sandwich factors ``(a, f, aB, aA, aAS, fE, fBAS)`` without a solve, from the data ``d``
    (:func:`_bounds` or :func:`_data`).

    Two free bounds, the smaller taken factor by factor: ``W_a <= P / lmin(Q + K'RK)``
    and ``W_f <= Sigma / lmin(Sigma_eff)`` (``T^{-1}`` is a positive map and
    ``Q + K'RK >= lmin I``); and ``|W_a|, |W_f| <= tr(W_f) = tr(W_a) <= tr(Sigma) /
    lmin(Sigma_eff)`` (the two operators are adjoint, ``tr T^{-1}(X) = tr(X W_a)``,
    which also gives ``|T^{-1}(B B')| <= tr(B' W_a B)``). Infinite when both
    ``Q + K'RK`` and ``Sigma_eff`` are singular: then the solves decide.
    """
    inf = math.inf
    sy = _system(pt.lqr)
    q = sy.q
    if not q > 0 and not d["cheap"]:  # tier 1 takes lmin(Q) = 0 as it is (an upper bound still)
        K = _np64(pt.K)
        q = _lmin(sy.Q + K.T @ sy.R @ K, sy.eps)
    ca = 1 / q if q > 0 else inf
    cf = 1 / sy.sm if sy.sm > 0 else inf
    nS, nB, nAS = d["nS"], d["nB"], d["nAS"]
    tW = d["trS"] * cf
    aB = _root(ca, d["tBPB"], tW, nB**2)
    aAS = _root(ca, d["tASPAS"], tW, nAS**2)
    return (
        min(_times(ca, d["nP"]), tW), min(_times(cf, nS), tW),
        aB, _root(ca, d["tAPA"], tW, d["nA"] ** 2), aAS,
        _root(cf, d["tESE"], tW, d["nE"] ** 2),
        min(_times(cf, nS * nB * nAS), aB * aAS),
    )


def _exact_factors(pt):
    """The factors of :func:`_free_factors`, from four extra Stein solves with the powers (or Schur
    factors) already computed."""
    s = pt.lqr
    B, Acl, E, S = (x.detach() for x in (s.B, pt.Acl, pt.E, pt.Sigma))
    AS = Acl @ S
    eye = torch.eye(s.n, dtype=s.dtype, device=s.device)
    Wf, WB, WX = _plain_solve(pt, torch.stack([eye, B @ B.mT, AS @ AS.mT]), adjoint=False)
    Wa = _plain_solve(pt, eye, adjoint=True)
    return (
        _n2((Wa + Wa.mT) / 2), _n2((Wf + Wf.mT) / 2),
        _root_top(B.mT @ Wa @ B), _root_top(Acl.mT @ Wa @ Acl),
        _root_top(AS.mT @ Wa @ AS), _root_top(E @ Wf @ E.mT),
        math.sqrt(_n2(WB) * _n2(WX)),
    )


_FINFO = {}


def _finfo(dtype):
    """``(eps, tiny)`` of ``dtype``, cached (``torch.finfo`` is slow to construct)."""
    f = _FINFO.get(dtype)
    if f is None:
        fi = torch.finfo(dtype)
        f = _FINFO[dtype] = (fi.eps, fi.tiny)
    return f


def _relative_one(pt, what, tier, lam_norm):
    """The estimated relative error of ``what`` at ``tier`` ("bounds", "free" or "exact").

    Numerators take the data's upper bounds, the scales its lower bounds.
    ``lam_norm=None`` (for the Hessian) gives the largest value over every
    ``|Lambda|``: ``(a + b x) / (c + d x) <= max(a / c, b / d)``.
    """
    d = _bounds(pt) if tier == "bounds" else _data(pt)
    if what != "E" and not d["has_S"]:
        return math.inf
    return _relative(pt, what, d, _cached(pt, tier, d), lam_norm)


def _relative(pt, what, d, q, lam_norm):
    dE, dgrad, dlam, dH_gn, cond = q
    g, f = pt.lqr.gamma, ESTIMATE_FACTOR
    eps, tiny = _finfo(pt.lqr.dtype)
    if what == "cost":
        return f * cond * eps
    if what == "E":
        return f * dE / max(d["sE_lo"], tiny)
    if what == "grad":
        return f * dgrad / max(d["sgrad_lo"], tiny)
    sH = max(2 * d["nS"] * d["nG_lo"], tiny)
    if lam_norm is None:
        return f * max((g * dlam + dH_gn) / sH, eps * cond)
    lam_term = eps * cond * g * lam_norm if lam_norm else 0.0
    return f * (g * dlam + dH_gn + lam_term) / (sH + g * lam_norm)


def _relatives(pt, d, q):
    """:func:`_relative` of E and, with Sigma in ``d``, of the gradient and the Hessian (any Lambda)."""
    return {w: _relative(pt, w, d, q, None) for w in (("E", "grad", "hessian") if d["has_S"] else ("E",))}


def _tier1(pt):
    """Tier 1's estimates at ``pt`` for E and, once Sigma is there, the gradient and the Hessian (any Lambda)."""
    pt.E  # noqa: B018 - computing E runs its own check, which fills the cache
    pd = pt.__dict__
    t = pd.get("_conditioning_tier1")
    if t is None or ("grad" not in t and "Sigma" in pd):
        d = _bounds(pt)
        t = _relatives(pt, d, _quantities(pt, _free_factors(pt, d), d))
        pd["_conditioning_tier1"] = t
    return t


def _cached(pt, tier, d):
    key = "_conditioning_q_" + tier
    q = pt.__dict__.get(key)
    if q is None or q[0] is not d:
        W = _exact_factors(pt) if tier == "exact" else _free_factors(pt, d)
        q = pt.__dict__[key] = (d, _quantities(pt, W, d))
    return q[1]


def estimates(pt, exact=True, lam_norm=None):
    """Estimated relative errors at a :class:`lqrlib.PolicyPoint`, per quantity.

    Parameters
    ----------
    pt : PolicyPoint
    exact : bool
        Use the four extra solves (``True``) or only the free sandwich
        ``W <= P / lmin(Q + K'RK)`` (``False``: an upper bound of the same
        estimate, no solve; infinite when Q or ``Sigma_eff`` is singular).
    lam_norm : float, optional
        ``|Lambda|_F`` if known (it enters the Hessian's scale); 0 by default,
        which makes the Hessian's estimate conservative.

    Returns
    -------
    dict
        ``cost`` (``ESTIMATE_FACTOR cond eps``; also P and Sigma), ``E`` (the
        residual and the natural / Gauss-Newton directions), ``grad``,
        ``hessian`` (also the Hessian-vector products and the Newton
        direction), each relative to :func:`scales`; and ``condition``.
    """
    tier = "exact" if exact else "free"
    lam = 0.0 if lam_norm is None else lam_norm
    out = {w: _relative_one(pt, w, tier, lam) for w in ("cost", "E", "grad", "hessian")}
    out["condition"] = _cached(pt, tier, _data(pt))[4]
    return out


_NAMES = {"E": "residual E (natural and Gauss-Newton directions)", "grad": "gradient",
          "hessian": "Hessian (its products, Newton direction)"}


def check(pt, what, lam_norm=None):
    """Warn once per point if ``estimates(pt)[what]`` exceeds the bound (:class:`lqrlib.IllConditionedWarning`).

    Three tiers, each an upper bound of the next, and the first that rules
    a warning out decides: :func:`_bounds` (four norms, no product),
    :func:`_data` (two ``n^3`` products, no solve) and the four extra
    solves (cached on ``pt``), the first two with the free sandwich
    (:func:`_free_factors`). ``lam_norm`` (``|Lambda|_F``, for
    ``what="hessian"``) may be a function that returns it (or None when it
    cannot be known yet: the check is then left for a later call); it is
    called only when the bound for every ``|Lambda|`` cannot decide.
    """
    if not ENABLED:
        return
    pd = pt.__dict__
    done = pd.get("_checked")
    if done is None:
        done = pd["_checked"] = set()
    if what in done or "_warned" in pd:
        return
    done.add(what)
    bound = WARN_RTOL.get(pt.lqr.A.dtype, 1e-2)
    # tier 1, unless tier 2's data is already there
    if "_conditioning_data" not in pd and _tier1(pt).get(what, math.inf) <= bound:
        return
    if what == "hessian" and _relative_one(pt, what, "free", None) <= bound:  # for any |Lambda|
        return
    if callable(lam_norm):
        lam = lam_norm()
        if lam is None:  # it cannot be known here (zero directions): left for a later call
            done.discard(what)
            return
    else:
        lam = 0.0 if lam_norm is None else lam_norm
    if _relative_one(pt, what, "free", lam) <= bound:
        return
    est = estimates(pt, exact=True, lam_norm=lam)
    if est[what] > bound:
        pt.__dict__["_warned"] = True  # one warning per point, naming every quantity over the bound
        over = ", ".join(f"{_NAMES[k]} {est[k]:.2g}" for k in _NAMES if est[k] > bound)
        warnings.warn(
            f"ill-conditioned problem: at this K the estimated relative errors in {pt.lqr.dtype} are: {over} "
            f"(bound {bound:g}; first-order estimates with the Stein condition {est['condition']:.3g} and the "
            "actual right-hand sides, relative to the size of the terms that cancel; the contract is stated in "
            "lqrlib.IllConditionedWarning)",
            IllConditionedWarning,
            stacklevel=_user_stacklevel(),
        )


def check_hvp(pt, V, HV):
    """:func:`check` for Hessian-vector products ``HV = (H + gamma Lambda) V`` (directions ``(..., m, n)``).

    The scale of the Hessian's error is taken from the products themselves:
    ``gamma |Lambda V| / |V|`` (Frobenius over the batch) stands for ``gamma |Lambda|``.
    Zero directions say nothing about it: they are not checked.
    """
    if not ENABLED or "hessian" in pt.__dict__.get("_checked", ()) or "_warned" in pt.__dict__:
        return

    def lam_norm():
        G, S = pt.G, pt.Sigma
        with torch.no_grad():
            nV, nL = torch.stack((_vn(V), _vn(HV - 2 * (G @ V @ S)))).tolist()
        return None if nV == 0 else nL / (pt.lqr.gamma * nV)

    check(pt, "hessian", lam_norm)


def row_scaling(lqr):
    """Powers of two ``t_i`` that equalize the rows of B (1 for a zero row): ``x = diag(t) x~`` is exact in floats."""
    B = lqr.B.detach().cpu().numpy()
    r = np.abs(B).max(axis=1)
    return np.where(r > 0, np.exp2(np.round(np.log2(np.where(r > 0, r, 1.0)))), 1.0)


_VEC_EYE = {}


def _vec_eye(n, dtype, device):
    """``vec(I_n)`` as a column, cached (I is symmetric, so the stacking order does not matter)."""
    key = (n, dtype, device)
    e = _VEC_EYE.get(key)
    if e is None:
        e = _VEC_EYE[key] = torch.eye(n, dtype=dtype, device=device).reshape(n * n, 1)
    return e


def kronecker_solve(T, rhs, what="the Kronecker solve", rhs_min=0.0):
    """``T^{-1} rhs`` by LU, with the condition estimate ``|T^{-1}(I)|`` from the same factors.

    ``T = I - gamma (M kron M)``; ``T^{-1}`` is a positive map, so its norm on
    symmetric matrices is ``|T^{-1}(I)|_2`` (exactly): one more solve, of
    ``vec(I)``, with the same factors (its Frobenius norm, an upper bound,
    decides first; the eigenvalue problem only when it cannot rule a
    warning out). Warns (:class:`lqrlib.IllConditionedWarning`) when
    ``ERROR_FACTOR * cond * eps`` exceeds :func:`lqrlib.linalg.warn_rtol`, as
    :class:`lqrlib.linalg.SteinSolver` does.

    ``rhs_min``, a lower bound on the smallest eigenvalue of the symmetric
    matrix whose ``vec`` is ``rhs`` (0 if unknown), may spare that solve:
    ``C >= rhs_min I`` gives ``T^{-1}(I) <= T^{-1}(C) / rhs_min``, so the
    solution's own norm over ``rhs_min`` bounds the condition.
    """
    LU, piv = torch.linalg.lu_factor(T)
    cols = rhs if rhs.dim() == 2 else rhs.unsqueeze(-1)
    X = torch.linalg.lu_solve(LU, piv, cols)
    X = X if rhs.dim() == 2 else X.squeeze(-1)
    if not ENABLED:
        return X
    eps = _finfo(T.dtype)[0]
    bound = warn_rtol(T.dtype)
    if rhs_min > 0 and ERROR_FACTOR * _norm(X) / rhs_min * eps <= bound:
        return X
    n = math.isqrt(T.shape[0])
    with torch.no_grad():
        w = torch.linalg.lu_solve(LU.detach(), piv, _vec_eye(n, T.dtype, T.device)).squeeze(-1)
    # |W|_F >= |(W + W')/2|_F >= lmax((W + W')/2), and finite only if every entry is:
    # when it already rules the warning out, the eigenvalue problem is not needed
    if ERROR_FACTOR * _norm(w) * eps <= bound:
        return X
    Wn = _np64(unvec(w, n, n))
    cond = float(np.linalg.eigvalsh((Wn + Wn.T) / 2)[-1]) if np.all(np.isfinite(Wn)) else math.inf
    if not math.isfinite(cond):
        cond = math.inf
    est = ERROR_FACTOR * cond * eps
    if est > bound:
        warnings.warn(
            f"ill-conditioned problem: {what} (an LU of order n^2) has condition at least {cond:.3g} "
            f"(|T^(-1)(I)|, from its LU factors), so results may carry a relative error up to about "
            f"{est:.2g} in {T.dtype} (bound {bound:g})",
            IllConditionedWarning,
            stacklevel=_user_stacklevel(),
        )
    return X


def weight_floors(lqr):
    """``(lmin(Q), lmin(Sigma_eff))`` of ``lqr``, 0 where zero up to rounding (cached on the system).

    Lower bounds on the smallest eigenvalues of the right-hand sides of Eqs 8
    and 18 (``Q + K'RK >= Q``), for :func:`kronecker_solve`'s ``rhs_min``.
    """
    sy = _system(lqr)
    return sy.q, sy.sm


def gain_forward_error(lqr, K, P):
    """Estimated relative forward error of a Riccati gain ``K`` (``|dK| / |K|``).

    The Riccati residual cannot judge ``K*`` when the closed loop at ``K*`` is
    slow (``q -> 0`` with a marginal mode): the error of ``P`` is then the
    rounding of the equation amplified by the closed-loop Stein condition
    ``c = |T*^{-1}(I)|`` at ``K*`` (the Fréchet derivative of the Riccati map at
    its fixed point is ``T*``). A rounding residual ``eps D Z D`` of the
    equation (``D = diag(P_ii)^(1/2)``: rounding is relative to the entries,
    and ``|P_ij| <= (P_ii P_jj)^(1/2)``) moves P by ``dP = T*^{-1}(eps D Z D)`` and the gain by
    ``dK = G^{-1} gamma B' dP (A - B K*)`` (first order). ``Z`` is drawn at
    random (three symmetric samples, ``|Z|_2 = 1``, fixed seed: small-sample
    statistical condition estimation, Kenney and Laub 1994), since a
    worst-case sandwich bound would be off by ``cond^(1/2)`` for a slow mode
    that B does not reach. The largest ``|dK|``, times
    :data:`ESTIMATE_FACTOR`, is returned relative to ``|K|`` (or to
    ``|G^{-1} gamma B' P A|`` if that is larger, the size of the terms).
    When the rows of ``B`` differ in scale by ``2^10`` or more, the same
    estimate is also made in the row-scaled coordinates ``x = T x~`` (``T``
    diagonal, powers of two, as in :func:`lqrlib.riccati.optimal_gain`'s
    fallback; the error of ``K T``, each column of ``K`` weighted by its
    state's scale), and the smaller of the two is returned.
    """
    t = row_scaling(lqr)
    A, B, K, P = lqr.A, lqr.B, K.detach(), P.detach()
    est = _gain_error(lqr, A, B, K, P)
    if t.max() / t.min() >= 2.0**10:  # issue 16, case 5
        tt = torch.as_tensor(t, dtype=lqr.dtype, device=lqr.device)
        scaled = A * tt[None, :] / tt[:, None], B / tt[:, None], K * tt[None, :], P * tt[:, None] * tt[None, :]
        est = min(est, _gain_error(lqr, *scaled))
    return est


def _gain_error(lqr, A, B, K, P, samples=3):
    g, n = lqr.gamma, lqr.n
    eps = torch.finfo(lqr.dtype).eps
    Acl = A - B @ K
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            stein = SteinSolver(Acl, g, warn=False)
    except NotStabilizingError:  # the closed loop is not known to be stable in these coordinates
        return math.inf
    # small-sample statistical condition estimation (Kenney and Laub 1994): the rounding
    # residual of P taken as eps |P| Z, Z random symmetric with |Z|_2 = 1 (fixed seed)
    gen = torch.Generator(device="cpu").manual_seed(0)
    Z = torch.randn(samples, n, n, generator=gen, dtype=torch.float64).to(dtype=lqr.dtype, device=lqr.device)
    Z = Z + Z.mT
    Z = Z / torch.linalg.matrix_norm(Z, 2)[:, None, None]
    d = torch.sqrt(torch.diagonal(P).abs().clamp(min=torch.finfo(lqr.dtype).tiny))
    with torch.no_grad():
        dP = stein.solve_adjoint(d[:, None] * Z * d[None, :])
    G = lqr.R + g * B.mT @ P @ B
    dK = torch.linalg.solve(G, g * B.mT @ dP @ Acl)  # dK = G^{-1} gamma B' dP Acl*, first order
    err = eps * max(_n2(x) for x in dK)
    size = max(_n2(K), _n2(torch.linalg.solve(G, g * B.mT @ P @ A)), torch.finfo(lqr.dtype).tiny)
    return ESTIMATE_FACTOR * err / size


def _gain_error_free(lqr, K, P, q=None):
    """An upper bound of :func:`_gain_error` without a solve.

    With the residual sandwiched by ``eps max_i P_ii`` and ``W_a <= P / q``
    for any ``q <= lmin(Q + K'RK)``, ``|B' dP Acl| <= eps max_i P_ii
    tr(B'PB)^{1/2} tr(Acl'P Acl)^{1/2} / q``, and ``G >= R`` bounds
    ``|G^{-1}|``. At a Riccati gain Eq 8 holds, so ``tr(Acl'P Acl) <= (tr P -
    tr Q) / gamma`` (plus ``eps^(1/2) tr P``, more than the residual that
    :func:`lqrlib.riccati.optimal_gain` accepts), and ``K = G^{-1}
    gamma B'PA`` is the size of the terms. ``q`` defaults to
    ``lmin(Q + K'RK)`` (0 where zero up to rounding); infinite if it is 0.
    """
    g, sy = lqr.gamma, _system(lqr)
    eps, tiny = _finfo(lqr.dtype)
    K, P = _plain(K), _plain(P)
    # in torch, where the polishing steps have just been: one pass, one transfer
    terms = [P.trace(), P.diagonal().abs().max(), _dot(lqr.B, P @ lqr.B), _vn(K)]
    if q is None:
        lam = torch.linalg.eigvalsh(lqr.Q + K.mT @ lqr.R @ K)
        terms += [lam[0], lam[-1]]
    v = torch.stack(terms).tolist()
    trP, dmax, tBPB, nK = v[:4]
    if q is None:
        q = _floor(v[4], v[5], lqr.n, eps)
    if not (q > 0 and sy.rmin > 0):
        return math.inf
    tAPA = max(trP - sy.trQ + math.sqrt(eps) * abs(trP), 0.0) / g
    bound = dmax / q * math.sqrt(max(tBPB, 0.0) * tAPA)
    return ESTIMATE_FACTOR * g * eps * bound / sy.rmin / max(nK, tiny)


def check_optimal_gain(lqr, K, P, how="optimal_gain"):
    """Warn (:class:`lqrlib.IllConditionedWarning`) if :func:`gain_forward_error` exceeds the bound."""
    if not ENABLED:
        return
    bound = warn_rtol(lqr.dtype)
    # lmin(Q + K'RK), not lmin(Q): a nearly singular Q (the pendulum's) is seen through K
    if _gain_error_free(lqr, K, P) <= bound:
        return
    est = gain_forward_error(lqr, K, P)
    if est > bound:
        warnings.warn(
            f"ill-conditioned problem: {how} returned K* with an estimated relative forward error up to about "
            f"{est:.2g} in {lqr.dtype} (bound {bound:g}), although its Riccati residual is small: the Riccati "
            "equation is ill-conditioned at K* (the Stein operator of the closed loop at K*, whose spectral radius "
            f"rho(sqrt(gamma) (A - B K*)) is {lqr.discounted_radius(K):.12g}, amplifies the rounding of P); the "
            "contract is stated in lqrlib.IllConditionedWarning",
            IllConditionedWarning,
            stacklevel=_user_stacklevel(),
        )


