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
:func:`scales`). Everything is ``O(n^3)``: a handful of products and, only
when a free bound cannot rule a warning out, four extra Stein solves with the
powers (or Schur factors) already computed.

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
    "check_gain",
    "check_hvp",
    "estimates",
    "gain_forward_error",
    "kronecker_solve",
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


def _fro(X):
    return float(torch.linalg.vector_norm(X.detach())) if X.numel() else 0.0


def _root_top(X):
    """``|X|_2^{1/2}`` for a (numerically) PSD ``X``: ``|W^{1/2} Y|_2`` when ``X = Y' W Y``."""
    X = X.detach()
    return math.sqrt(max(float(torch.linalg.eigvalsh((X + X.mT) / 2)[-1]), 0.0))


def _root_trace(X):
    """``tr(X)^{1/2} >= |X|_2^{1/2}`` for a PSD ``X`` (no eigenvalue problem)."""
    return math.sqrt(max(float(torch.diagonal(X.detach(), dim1=-2, dim2=-1).sum()), 0.0))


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


def _lambda_min(lqr, key):
    """Smallest eigenvalue of ``lqr.Q`` or ``lqr.Sigma_eff``, cached on the system (they do not change)."""
    cache = lqr.__dict__.setdefault("_conditioning_min", {})
    if key not in cache:
        cache[key] = float(np.linalg.eigvalsh(_np64(getattr(lqr, key)))[0])
    return cache[key]


def _np64(t):
    t = t.detach()
    if t.dtype == torch.float64 and t.device.type == "cpu":
        return t.numpy()  # no copy
    return t.cpu().double().numpy()


def _system_data(lqr):
    """``B``, ``R`` (numpy), ``tr Q`` and ``|B|_F``, cached on the system while its tensors stay the same."""
    c = lqr.__dict__.get("_conditioning_system")
    if c is None or c[0] is not lqr.B or c[1] is not lqr.R or c[2] is not lqr.Q:
        B, R = _np64(lqr.B), _np64(lqr.R)
        vals = (B, R, float(np.trace(_np64(lqr.Q))), math.sqrt(float(np.vdot(B, B))))
        c = (lqr.B, lqr.R, lqr.Q, vals)
        lqr.__dict__["_conditioning_system"] = c
    return c[3]


def _data(pt):
    """Products and norms shared by every estimate at ``pt``, computed once (two ``n^3`` products).

    In numpy on the host: these are a handful of small products whose torch
    dispatch overhead would otherwise dominate for small ``n``. No
    more is needed: Eq 8 itself gives ``Acl' P Acl = (P - Q - K'RK) / gamma``.
    """
    d = pt.__dict__.get("_conditioning_data")
    if d is not None:
        return d
    pt.E  # noqa: B018 - computing E runs its own check, which fills the cache
    d = pt.__dict__.get("_conditioning_data")
    if d is not None:
        return d
    s, g = pt.lqr, pt.lqr.gamma
    B, R, trQ, nB = _system_data(s)
    P, S, E, Acl, K = (_np64(x) for x in (pt.P, pt.Sigma, pt.E, pt.Acl, pt.K))

    def fro(X):
        return math.sqrt(float(np.vdot(X, X)))

    BP = B.T @ P
    BPA = BP @ Acl
    BPB = BP @ B
    RK = R @ K
    nS = fro(S)
    AS = Acl @ S
    d = {
        "K": K,
        "nP": fro(P), "nS": nS, "nG": fro(R + g * BPB), "nB": nB, "nA": fro(Acl), "nE": fro(E),
        "nAS": fro(AS),
        "trS": float(S.trace()),
        "sE": fro(RK) + g * fro(BPA),
        "sgrad": 2 * (fro(RK @ S) + g * fro(BPA @ S)),
        "tBPB": float(BPB.trace()),
        "tAPA": max(float(P.trace() - trQ - np.vdot(K, RK)) / g, 0.0),  # tr(Acl' P Acl)
        "tASPAS": float(np.vdot(P @ AS, AS)),  # tr(Sigma Acl' P Acl Sigma)
        "tESE": float(np.vdot(E @ S, E)),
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


def _quantities(pt, W):
    """The first-order absolute error bounds, with ``W`` the dict of sandwich factors."""
    d, g = _data(pt), pt.lqr.gamma
    eps = torch.finfo(pt.lqr.dtype).eps
    dP, dS = eps * d["nP"], eps * d["nS"]  # backward errors of the two solves
    dE = g * dP * W["aB"] * W["aA"] + eps * d["sE"]
    dgrad = 2 * g * dP * W["aB"] * W["aAS"] + 2 * dS * W["fE"] * math.sqrt(W["f"]) + eps * d["sgrad"]
    # Lambda V = -2 B' dP[V] Acl Sigma + (2/gamma) E dSigma[V], both linear in E: its
    # error from dE (the dominant, squared-condition term), per unit |V|, L and L'
    dlam = 4 * dE * (2 * W["aB"] * W["aAS"] + 2 * W["fBAS"])
    dG = g * dP * W["aB"] ** 2
    dH_gn = 2 * dS * W["f"] * d["nG"] + 2 * d["nS"] * dG
    return dE, dgrad, dlam, dH_gn, max(W["a"], W["f"])


def _free_factors(pt):
    """Sandwich factors without a solve.

    Two free bounds, the smaller taken factor by factor: ``W_a <= P / lmin(Q + K'RK)``
    and ``W_f <= Sigma / lmin(Sigma_eff)`` (``T^{-1}`` is a positive map and
    ``Q + K'RK >= lmin I``); and ``|W_a|, |W_f| <= tr(W_f) = tr(W_a) <= tr(Sigma) /
    lmin(Sigma_eff)`` (the two operators are adjoint, ``tr T^{-1}(X) = tr(X W_a)``,
    which also gives ``|T^{-1}(B B')| <= tr(B' W_a B)``). Infinite when both
    ``Q + K'RK`` and ``Sigma_eff`` are singular: then the solves decide.
    """
    s, d = pt.lqr, _data(pt)
    inf = math.inf
    q = _lambda_min(s, "Q")
    if not q > 0:
        K = d["K"]
        q = float(np.linalg.eigvalsh(_np64(s.Q) + K.T @ _np64(s.R) @ K)[0])
    sm = _lambda_min(s, "Sigma_eff")
    ca = 1 / q if q > 0 else inf
    cf = 1 / sm if sm > 0 else inf
    tW = d["trS"] * cf
    nA, nE = d["nA"], d["nE"]

    def root(x, y):
        return math.sqrt(max(min(x, y), 0.0))

    aB = root(ca * d["tBPB"] if d["tBPB"] > 0 else 0.0, tW * d["nB"] ** 2)
    aAS = root(ca * d["tASPAS"] if d["tASPAS"] > 0 else 0.0, tW * d["nAS"] ** 2)
    return {
        "a": min(ca * d["nP"], tW), "f": min(cf * d["nS"], tW),
        "aB": aB, "aA": root(ca * d["tAPA"] if d["tAPA"] > 0 else 0.0, tW * nA**2), "aAS": aAS,
        "fE": root(cf * d["tESE"] if d["tESE"] > 0 else 0.0, tW * nE**2),
        "fBAS": min(cf * d["nS"] * d["nB"] * d["nAS"], aB * aAS),
    }


def _exact_factors(pt):
    """Sandwich factors from four extra Stein solves with the powers (or Schur factors) already computed."""
    s = pt.lqr
    B, Acl, E, S = (x.detach() for x in (s.B, pt.Acl, pt.E, pt.Sigma))
    AS = Acl @ S
    eye = torch.eye(s.n, dtype=s.dtype, device=s.device)
    Wf, WB, WX = _plain_solve(pt, torch.stack([eye, B @ B.mT, AS @ AS.mT]), adjoint=False)
    Wa = _plain_solve(pt, eye, adjoint=True)
    return {
        "a": _n2((Wa + Wa.mT) / 2), "f": _n2((Wf + Wf.mT) / 2),
        "aB": _root_top(B.mT @ Wa @ B), "aA": _root_top(Acl.mT @ Wa @ Acl),
        "aAS": _root_top(AS.mT @ Wa @ AS), "fE": _root_top(E @ Wf @ E.mT),
        "fBAS": math.sqrt(_n2(WB) * _n2(WX)),
    }


def _relative(pt, q, lam_norm):
    dE, dgrad, dlam, dH_gn, cond = q
    d, g = _data(pt), pt.lqr.gamma
    eps = torch.finfo(pt.lqr.dtype).eps
    f = ESTIMATE_FACTOR
    sH = 2 * d["nS"] * d["nG"] + g * lam_norm
    tiny = torch.finfo(pt.lqr.dtype).tiny
    return {
        "cost": f * cond * eps,
        "E": f * dE / max(d["sE"], tiny),
        "grad": f * dgrad / max(d["sgrad"], tiny),
        "hessian": f * (g * dlam + dH_gn + eps * cond * g * lam_norm) / max(sH, tiny),
        "condition": cond,
    }


_FINFO = {}


def _finfo(dtype):
    """``(eps, tiny)`` of ``dtype``, cached (``torch.finfo`` is slow to construct)."""
    f = _FINFO.get(dtype)
    if f is None:
        fi = torch.finfo(dtype)
        f = _FINFO[dtype] = (fi.eps, fi.tiny)
    return f


def _free_relative(pt, what, lam_norm, dtype):
    """``_relative(pt, _cached(pt, "free"), lam_norm)[what]``, computing only that entry."""
    dE, dgrad, dlam, dH_gn, cond = _cached(pt, "free")
    d, g = _data(pt), pt.lqr.gamma
    eps, tiny = _finfo(dtype)
    f = ESTIMATE_FACTOR
    if what == "E":
        return f * dE / max(d["sE"], tiny)
    if what == "grad":
        return f * dgrad / max(d["sgrad"], tiny)
    sH = 2 * d["nS"] * d["nG"] + g * lam_norm
    return f * (g * dlam + dH_gn + eps * cond * g * lam_norm) / max(sH, tiny)


def _cached(pt, kind):
    key = "_conditioning_" + kind
    if key not in pt.__dict__:
        _data(pt)  # computing E first runs its own check, which may fill this cache (then once is enough)
    if key not in pt.__dict__:
        W = _exact_factors(pt) if kind == "exact" else _free_factors(pt)
        pt.__dict__[key] = _quantities(pt, W)
    return pt.__dict__[key]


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
    return _relative(pt, _cached(pt, "exact" if exact else "free"), 0.0 if lam_norm is None else lam_norm)


_NAMES = {"E": "residual E (natural and Gauss-Newton directions)", "grad": "gradient",
          "hessian": "Hessian (its products, Newton direction)"}


def check(pt, what, lam_norm=None):
    """Warn once per point if ``estimates(pt)[what]`` exceeds the bound (:class:`lqrlib.IllConditionedWarning`).

    The free sandwich decides first (three ``n^3`` products, no solve); only
    if it cannot rule a warning out are the four extra solves made (cached on ``pt``).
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
    dtype = pt.lqr.A.dtype
    bound = WARN_RTOL.get(dtype, 1e-2)
    lam = 0.0 if lam_norm is None else lam_norm
    if _free_relative(pt, what, lam, dtype) <= bound:
        return
    est = _relative(pt, _cached(pt, "exact"), lam)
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
    """
    if not ENABLED or "hessian" in pt.__dict__.get("_checked", ()) or "_warned" in pt.__dict__:
        return
    # on the host: a few small products, whose torch dispatch would dominate for small n
    V, HV, G, S = _np64(V), _np64(HV), _np64(pt.G), _np64(pt.Sigma)
    nV = math.sqrt(float(np.vdot(V, V)))
    if nV == 0:
        return
    lam_v = HV - 2 * (G @ V @ S)
    lam = math.sqrt(float(np.vdot(lam_v, lam_v))) / (pt.lqr.gamma * nV)
    check(pt, "hessian", lam)


def row_scaling(lqr):
    """Powers of two ``t_i`` that equalize the rows of B (1 for a zero row): ``x = diag(t) x~`` is exact in floats."""
    B = lqr.B.detach().cpu().numpy()
    r = np.abs(B).max(axis=1)
    return np.where(r > 0, np.exp2(np.round(np.log2(np.where(r > 0, r, 1.0)))), 1.0)


def kronecker_solve(T, rhs, what="the Kronecker solve"):
    """``T^{-1} rhs`` by LU, with the condition estimate ``|T^{-1}(I)|`` from the same factors.

    ``T = I - gamma (M kron M)``; ``T^{-1}`` is a positive map, so its norm on
    symmetric matrices is ``|T^{-1}(I)|_2`` (exactly), one extra solve of
    order ``n^2`` with the LU already computed (its Frobenius norm, an upper
    bound, decides first; the eigenvalue problem only when it cannot rule a
    warning out). Warns
    (:class:`lqrlib.IllConditionedWarning`) when
    ``ERROR_FACTOR * cond * eps`` exceeds :func:`lqrlib.linalg.warn_rtol`, as
    :class:`lqrlib.linalg.SteinSolver` does.
    """
    LU, piv = torch.linalg.lu_factor(T)
    X = torch.linalg.lu_solve(LU, piv, rhs if rhs.dim() == 2 else rhs.unsqueeze(-1))
    X = X if rhs.dim() == 2 else X.squeeze(-1)
    if ENABLED:
        nn = T.shape[0]
        n = math.isqrt(nn)
        eps = torch.finfo(T.dtype).eps
        bound = warn_rtol(T.dtype)
        with torch.no_grad():
            # vec(I) as a column (I is symmetric, so the stacking order does not matter)
            w = torch.linalg.lu_solve(LU.detach(), piv, torch.eye(n, dtype=T.dtype, device=T.device).reshape(nn, 1))
            # |W|_F >= |(W + W')/2|_F >= lmax((W + W')/2), and finite only if every entry is:
            # when it already rules the warning out, the eigenvalue problem is not needed
            if ERROR_FACTOR * float(torch.linalg.vector_norm(w)) * eps <= bound:
                return X
            W = unvec(w.squeeze(-1), n, n)
        Wn = _np64(W)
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


def _gain_error_free(lqr, K, P):
    """An upper bound of :func:`_gain_error` without a solve: ``W_a <= P / lmin(Q + K'RK)``.

    With the residual sandwiched by ``eps max_i P_ii``, ``|B' dP Acl| <=
    eps max_i P_ii tr(B'PB)^{1/2} tr(Acl'P Acl)^{1/2} / lmin``. Infinite if
    ``Q + K'RK`` is singular.
    """
    g = lqr.gamma
    eps, tiny = _finfo(lqr.dtype)
    # on the host: a few small products and two m x m / n x n eigenvalue problems
    A, B, Q, R, K, P = (_np64(x) for x in (lqr.A, lqr.B, lqr.Q, lqr.R, K, P))
    q = float(np.linalg.eigvalsh(Q + K.T @ R @ K)[0])
    if not q > 0:
        return math.inf
    Acl = A - B @ K
    PB, PA = P @ B, P @ Acl
    G = R + g * (B.T @ PB)
    gmin = float(np.linalg.eigvalsh(G)[0])
    if not gmin > 0:
        return math.inf
    bound = float(np.abs(np.diagonal(P)).max()) / q * math.sqrt(
        max(float(np.vdot(B, PB)), 0.0) * max(float(np.vdot(Acl, PA)), 0.0))
    dK = g * eps * bound / gmin
    X = np.linalg.solve(G, g * (B.T @ P @ A))
    size = max(math.sqrt(float(np.vdot(K, K))), math.sqrt(float(np.vdot(X, X))), tiny)
    return ESTIMATE_FACTOR * dK / size


def check_gain(lqr, K, P, how="optimal_gain"):
    """Warn (:class:`lqrlib.IllConditionedWarning`) if :func:`gain_forward_error` exceeds the bound."""
    if not ENABLED:
        return
    bound = warn_rtol(lqr.dtype)
    if _gain_error_free(lqr, K.detach(), P.detach()) <= bound:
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


