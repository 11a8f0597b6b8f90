"""First-order error estimates behind the accuracy contract (:class:`lqrlib.IllConditionedWarning`).

``pt.accuracy`` (:class:`PointAccuracy`) for ``E`` (natural, Gauss-Newton directions), the gradient, the Hessian
and its products; :func:`gain_forward_error` for ``K*``. A rounding residual ``r`` of the solve for ``P`` gives
``-|r| W_a <= dP <= |r| W_a``, ``W_a = T_adj^{-1}(I)`` (``W_f = T^{-1}(I)`` for Sigma): a slow mode unseen by Q has
``P v = 0`` but ``W_a``, Sigma ``~ 1 / (1 - rho^2)`` along ``v``, so ``E Sigma`` can err like ``cond^2 eps``.
Sandwiches ``|B' dP X| <= |r| |W_a^{1/2} B|_2 |W_a^{1/2} X|_2``, ``|E dSigma| <= |r'| |E W_f E'|_2^{1/2}
|W_f|_2^{1/2}`` bound each first-order term. A check stops at the first of three tiers (each bounds the next)
that rules a warning out: four norms (:meth:`Sizes.bounded`), two ``n^3`` products (:meth:`Sizes.computed_at`),
four Stein solves."""

from __future__ import annotations

import functools
import math
import warnings
from collections import namedtuple
from types import SimpleNamespace

import numpy as np
import scipy.linalg
import torch

from .errors import IllConditionedWarning, NotStabilizingError
from .linalg import SteinSolver, _user_stacklevel, stein_warning, warn_rtol

#: Safety factor on the first-order bounds for the solves' own rounding (as ``linalg.ERROR_FACTOR`` for P, Sigma).
ESTIMATE_FACTOR = 20.0

#: Up to this many parameters, :meth:`PointAccuracy.check_hvp` forms Lambda for its norm (the Hessian's scale).
HVP_LAMBDA_SIZE = 64

_vn = torch.linalg.vector_norm


@functools.cache
def _finfo(dtype):
    """``(eps, tiny)`` of ``dtype`` (``torch.finfo`` is slow to construct)."""
    return torch.finfo(dtype).eps, torch.finfo(dtype).tiny


def _plain(X):
    """``X`` without its graph (detaching, which costs more than a small norm, only when it has one)."""
    return X.detach() if X.requires_grad else X


def _norm(X):
    return _vn(_plain(X)).item()


def _n2(X):
    return float(torch.linalg.matrix_norm(X.detach(), 2)) if X.numel() else 0.0


def _root_top(X):
    """``|X|_2^{1/2}`` for a (numerically) PSD ``X``: ``|W^{1/2} Y|_2`` when ``X = Y' W Y``."""
    return math.sqrt(max(float(torch.linalg.eigvalsh((X + X.mT).detach() / 2)[-1]), 0.0))


def _np64(t):
    return _plain(t).numpy() if t.is_cpu and t.dtype is torch.float64 else t.detach().cpu().double().numpy()


def _dot(X, Y):
    return torch.vdot(X.reshape(-1), Y.reshape(-1))


def _floor(lo, hi, n, eps):
    """Smallest eigenvalue ``lo`` of an n x n PSD matrix (largest ``hi``), or 0 if it is rounding (bounds nothing)."""
    return lo if lo > n * eps * max(abs(hi), abs(lo)) else 0.0


def _lmin(X, eps):
    lam = np.linalg.eigvalsh(X)
    return _floor(float(lam[0]), float(lam[-1]), X.shape[0], eps)


def _times(c, x):
    """A bound ``c`` in ``[0, inf]`` times a computed PSD form ``x``: unbounded when ``c`` is, even for ``x = 0``."""
    return math.inf if c == math.inf else c * max(x, 0.0)


def _root(c1, x1, c2, x2):
    """``min(c1 x1, c2 x2)^{1/2}``, the smaller branch of a sandwich (each as :func:`_times`)."""
    return math.sqrt(min(_times(c1, x1), _times(c2, x2)))


class Weights:
    """A system's constants, once (``LQR._weights``): ``q``, ``sm``: lmin of Q, ``Sigma_eff`` (0 where rounding);
    ``rmin``, ``rtop``: R's extreme eigenvalues; ``nRF``, ``nA``, ``nB``: ``|R|, |A|, |B|``; ``trQ``; ``BBt``."""

    def __init__(self, lqr):
        self.Q, self.R, self.eps = _np64(lqr.Q), _np64(lqr.R), _finfo(lqr.dtype)[0]
        r = np.linalg.eigvalsh(self.R)
        self.q, self.sm = _lmin(self.Q, self.eps), _lmin(_np64(lqr.Sigma_eff), self.eps)
        self.rmin, self.rtop, self.trQ = float(r[0]), float(r[-1]), float(np.trace(self.Q))
        self.nRF, self.nA, self.nB = (float(np.linalg.norm(_np64(x))) for x in (lqr.R, lqr.A, lqr.B))
        self.BBt = lqr.B.detach() @ lqr.B.detach().mT


class Sizes(namedtuple("Sizes", "computed has_sigma nP nS nE nK nB nA nAS nG nG_lo trS tBPB tAPA tASPAS tESE "
                               "sE sE_lo sgrad sgrad_lo")):
    """Norms and traces at a point: upper bounds, ``*_lo`` lower ones (tier 1), or values (``computed``, tier 2):
    Frobenius norms ``nP``, ``nS``, ``nE``, ``nK``, ``nB``, ``nA`` (``Acl``), ``nAS`` (``Acl Sigma``), ``nG``; ``trS``;
    ``tBPB = tr(B'PB)``, ``tAPA = tr(Acl'P Acl)``, ``tASPAS = tr(Sigma Acl'P Acl Sigma)``, ``tESE = <E Sigma,
    E>``; the scales ``sE``, ``sgrad``. ``has_sigma``: False when only E is bounded."""

    __slots__ = ()

    @classmethod
    def bounded(cls, pt, E, S):
        """Tier 1 from ``|P|``, ``|E|``, ``|K|``, ``|Acl|`` (``|Sigma|`` if ``S``): ``tr X <= n^{1/2} |X|``,
        ``tr(B'PB) <= |P| |B|^2``, ``tr(Acl'P Acl) <= (tr P - tr Q) / gamma`` (Eq 8), ``|B'P Acl|^2 <= tr(B'PB)
        tr(Acl'P Acl)``, ``|RK| + gamma |B'P Acl| >= max(lmin(R) |K|, |E|)``, ``Sigma >= Sigma_eff``,
        ``|G| >= |R|``."""
        g, w, n, rn = pt.lqr.gamma, pt.lqr._weights, pt.lqr.n, math.sqrt(pt.lqr.n)
        nP, nE, nK, nA = _norm(pt.P), _norm(E), _norm(pt.K), _norm(pt.Acl)  # one reduction each: cheaper than stacking
        tBPB = nP * w.nB**2
        tAPA = (max(rn * nP - w.trQ, 0.0) + n * w.eps * (rn * nP + w.trQ)) / g  # plus its own rounding
        sE, sE_lo = w.rtop * nK + g * math.sqrt(tBPB * tAPA), max(w.rmin * nK, nE)
        if S is None:  # E only: Sigma's terms unbounded (their branch of each sandwich unused)
            nS, nAS, trS, tASPAS, tESE, sgrad, sgrad_lo = (math.inf,) * 6 + (0.0,)
        else:
            nS = _norm(S)
            nAS, trS, tASPAS, tESE, sgrad, sgrad_lo = (
                nA * nS, rn * nS, nS**2 * tAPA, nS * nE**2, 2 * nS * sE, 2 * w.sm * sE_lo)
        return cls(False, S is not None, nP, nS, nE, nK, w.nB, nA, nAS, w.nRF + g * tBPB, w.nRF, trS,
                   tBPB, tAPA, tASPAS, tESE, sE, sE_lo, sgrad, sgrad_lo)

    @classmethod
    def computed_at(cls, pt, E):
        """Tier 2, two ``n^3`` products: ``gamma B'P Acl = RK - E``, ``tr(B'PB) = <P, BB'>``, ``Acl'P Acl = (P - Q -
        K'RK) / gamma`` (Eq 8); each PSD trace plus its own rounding (cancellation may make it small or negative)."""
        g, w, n = pt.lqr.gamma, pt.lqr._weights, pt.lqr.n
        P, S, E, Acl, K, G = (_plain(x) for x in (pt.P, pt.Sigma, E, pt.Acl, pt.K, pt.G))
        RK = pt.lqr.R @ K
        AS, ES, RKS = Acl @ S, E @ S, RK @ S
        nP, nS, nA, nAS, trP, trS, nE, nRK, nBPA, nRKS, nBPAS, nK, nG, pBB, kRK, tASPAS, tESE = (float(x) for x in (
            _vn(P), _vn(S), _vn(Acl), _vn(AS), P.trace(), S.trace(), _vn(E), _vn(RK),
            _vn(RK - E), _vn(RKS), _vn(RKS - ES), _vn(K), _vn(G),
            _dot(P, w.BBt), _dot(K, RK), _dot(P @ AS, AS), _dot(ES, E)))
        rP = n * w.eps * nP  # rounding of inner products with P, per unit of the other factor
        sE, sgrad = nRK + nBPA, 2 * (nRKS + nBPAS)
        tAPA = (max(trP - w.trQ - kRK, 0.0) + n * w.eps * (abs(trP) + w.trQ + nK * nRK)) / g
        return cls(True, True, nP, nS, nE, nK, w.nB, nA, nAS, nG, nG, trS, max(pBB, 0.0) + rP * w.nB**2, tAPA,
                   tASPAS + rP * nAS**2, tESE + n * w.eps * nS * nE**2, sE, sE, sgrad, sgrad)


class FirstOrder(namedtuple("FirstOrder", "E grad lam hessian_gn condition kappa")):
    """Absolute errors of ``E``, ``grad``, ``lam`` (Lambda, per unit ``|V|``), ``hessian_gn`` (``2 Sigma kron G``);
    ``condition = max(|W_a|, |W_f|)``; ``kappa``: the solves' backward error per ``eps |X|`` (:func:`_first_order`)."""

    __slots__ = ()


def _free_factors(pt, d):
    """Sandwich factors ``(a, f, aB, aA, aAS, fE, fBAS)`` from the sizes ``d``, without a solve: the smaller
    of ``W_a <= P / lmin(Q + K'RK)``, ``W_f <= Sigma / lmin(Sigma_eff)`` (positive maps) and ``|W| <= tr W_f
    = tr W_a <= tr Sigma / lmin(Sigma_eff)`` (adjoints); infinite if both weights are singular."""
    w, inf = pt.lqr._weights, math.inf
    # tier 1 takes lmin(Q) = 0 as it is (an upper bound still)
    q = w.q if w.q > 0 or not d.computed else _lmin(w.Q + _np64(pt.K).T @ w.R @ _np64(pt.K), w.eps)
    ca, cf = (1 / q if q > 0 else inf), (1 / w.sm if w.sm > 0 else inf)
    tW = d.trS * cf
    aB, aAS = _root(ca, d.tBPB, tW, d.nB**2), _root(ca, d.tASPAS, tW, d.nAS**2)
    return (min(_times(ca, d.nP), tW), min(_times(cf, d.nS), tW), aB, _root(ca, d.tAPA, tW, d.nA**2), aAS,
            _root(cf, d.tESE, tW, d.nE**2), min(_times(cf, d.nS * d.nB * d.nAS), aB * aAS))


def _exact_factors(pt, E):
    """The factors of :func:`_free_factors` from Stein solves (``W_f``, ``W_a``: the solver's own, cached)."""
    s, stein = pt.lqr, pt.stein
    B, Acl, E, S = (x.detach() for x in (s.B, pt.Acl, E, pt.Sigma))
    AS = Acl @ S
    Wf, Wa = stein._identity_solves
    with torch.no_grad():  # no graph, and not watched by the solver's own check
        WB, WX = stein._solve(torch.stack([B @ B.mT, AS @ AS.mT]), adjoint=False, graph=False)
    return (_n2((Wa + Wa.mT) / 2), _n2((Wf + Wf.mT) / 2), _root_top(B.mT @ Wa @ B), _root_top(Acl.mT @ Wa @ Acl),
            _root_top(AS.mT @ Wa @ AS), _root_top(E @ Wf @ E.mT), math.sqrt(_n2(WB) * _n2(WX)))


def _kappa(g, nA, nB, nK):
    """The solves' backward error per ``eps |X|`` with ``fl(A - BK)``'s (:func:`_first_order`)."""
    return 1 + 2 * g * nA * nB * nK / (1 + 2 * g * nA**2)


def _first_order(pt, W, d):
    """:class:`FirstOrder` from the sandwich factors ``W`` and the sizes ``d``. ``fl(A - BK)`` errs by ``eta =
    eps |B| |K|`` (cancellation, as for a huge K along B's null space): the residual ``2 gamma |Acl| eta |X|`` it
    adds to the solve for ``X = P, Sigma`` is ``kappa - 1`` times the solve's own, ``eps |X| (1 + 2 gamma |Acl|^2)``
    (that of ``F X F'``); and ``gamma |B'P dAcl| <= gamma tr(B'PB)^{1/2} |P|^{1/2} eta`` in E (``2 |Sigma|`` times
    that in the gradient)."""
    g, eps = pt.lqr.gamma, pt.lqr._weights.eps
    a, f, aB, aA, aAS, fE, fBAS = W
    eta = eps * d.nB * d.nK
    kappa = _kappa(g, d.nA, d.nB, d.nK)
    dP, dS = eps * d.nP * kappa, eps * d.nS * kappa  # backward errors of the two solves
    dAcl = g * math.sqrt(d.tBPB * d.nP) * eta  # E's own term of fl(A - BK)
    dE = g * dP * aB * aA + eps * d.sE + dAcl
    dgrad = 2 * g * dP * aB * aAS + 2 * dS * fE * math.sqrt(f) + eps * d.sgrad + 2 * d.nS * dAcl
    # Lambda V = -2 B' dP[V] Acl Sigma + (2/gamma) E dSigma[V], both linear in E: its error from dE
    # (the dominant, squared-condition term), per unit |V|, L and L'
    dlam = 4 * dE * (2 * aB * aAS + 2 * fBAS)
    dH_gn = 2 * dS * f * d.nG + 2 * d.nS * g * dP * aB**2
    # 0 * inf (a factor that vanishes times one that is not bounded) is not bounded either
    return FirstOrder(*(math.inf if x != x else x for x in (dE, dgrad, dlam, dH_gn, max(a, f), kappa)))


_NAMES = {"E": "residual E (natural and Gauss-Newton directions)", "grad": "gradient",
          "hessian": "Hessian (its products, Newton direction)"}


class PointAccuracy:
    """The error estimates at one :class:`lqrlib.PolicyPoint` (``pt.accuracy``), each tier computed once;
    :meth:`check`, :meth:`check_hvp`: the point's hooks (no-ops with ``LQR(check_accuracy=False)``);
    ``checked``: the quantities judged; ``warned``: whether it warned (once per point)."""

    def __init__(self, pt):
        self.pt, self.enabled, self.checked, self.warned = pt, pt.lqr.check_accuracy, set(), False
        self._E = self._bounds = self._sizes = None  # _E: the residual, from E's own check (the point stores it after)
        self._first, self._balanced = {}, None  # tier -> (its Sizes, FirstOrder); :meth:`balanced`

    def _residual(self):
        return self._E if self._E is not None else self.pt.E  # asking the point runs E's check first

    def sizes(self, tier):
        """The :class:`Sizes` of ``tier``: "bounds" (tier 1, again once the point has Sigma), else tier 2."""
        E = self._residual()  # first: E's check may fill the cache
        if tier != "bounds":
            self._sizes = self._sizes or Sizes.computed_at(self.pt, E)  # a Sizes is never empty
            return self._sizes
        S = vars(self.pt).get("Sigma")  # the point's Sigma if it has one (not forced)
        if self._bounds is None or self._bounds.has_sigma != (S is not None):
            self._bounds = Sizes.bounded(self.pt, E, S)
        return self._bounds

    def first_order(self, tier):
        """``(Sizes, FirstOrder)`` at ``tier``: "bounds" (tier 1), "free" (tier 2) or "exact" (four solves)."""
        d = self.sizes(tier)
        cached = self._first.get(tier)
        if cached is None or cached[0] is not d:
            W = _exact_factors(self.pt, self._residual()) if tier == "exact" else _free_factors(self.pt, d)
            cached = self._first[tier] = (d, _first_order(self.pt, W, d))
        return cached

    def relative(self, what, tier, lam_norm=None):
        """Estimated relative error of ``what`` at ``tier``; ``lam_norm=None``: the largest for any ``|Lambda|``
        (``(a + b x) / (c + d x) <= max(a / c, b / d)``)."""
        d, q = self.first_order(tier)
        g, f, (eps, tiny) = self.pt.lqr.gamma, ESTIMATE_FACTOR, _finfo(self.pt.lqr.dtype)
        if what == "E" or not d.has_sigma:
            return f * q.E / max(d.sE_lo, tiny) if what == "E" else math.inf
        if what in ("grad", "cost"):
            return f * (q.grad / max(d.sgrad_lo, tiny) if what == "grad" else q.condition * q.kappa * eps)
        sH = max(2 * d.nS * d.nG_lo, tiny)
        if lam_norm is None:
            return f * max((g * q.lam + q.hessian_gn) / sH, eps * q.condition * q.kappa)
        lam_term = eps * q.condition * q.kappa * g * lam_norm if lam_norm else 0.0
        return f * (g * q.lam + q.hessian_gn + lam_term) / (sH + g * lam_norm)

    def scales(self):
        """Sizes of the terms that cancel (a dict, Frobenius norms): ``E``: ``|R K| + gamma |B' P Acl|``; ``grad``:
        ``2 (|R K Sigma| + gamma |B' P Acl Sigma|)``; ``hessian_gn = 2 |Sigma| |G|`` (Hessian: + ``gamma |Lambda|``)."""
        d = self.sizes("free")
        return {"E": d.sE, "grad": d.sgrad, "hessian_gn": 2 * d.nS * d.nG}

    def estimates(self, exact=True, lam_norm=None):
        """Estimated relative errors (to :meth:`scales`), a dict: ``cost`` (also P, Sigma), ``E`` (also the natural
        and Gauss-Newton directions), ``grad``, ``hessian`` (also its products, the Newton direction), ``condition``.
        ``exact=False``: the free sandwich (upper bound, no solve); ``lam_norm``: ``|Lambda|_F`` (0: conservative)."""
        tier, lam = ("exact" if exact else "free"), (0.0 if lam_norm is None else lam_norm)
        out = {w: self.relative(w, tier, lam) for w in ("cost", "E", "grad", "hessian")}
        if exact and max(out.values()) > warn_rtol(self.pt.lqr.dtype) and (b := self.balanced()) is not self:
            # the smaller in balanced coordinates (units of the states), there for any |Lambda| (which they move)
            out = {w: min(v, b.relative(w, "exact")) for w, v in out.items()}
        out["condition"] = self.first_order(tier)[1].condition
        return out

    def check(self, what, E=None, lam_norm=None):
        """Warn once per point if ``estimates()[what]`` exceeds the bound, the first tier that rules it out
        deciding. ``E``: the residual, from E's own check; ``lam_norm`` (``|Lambda|_F``) may be a function,
        called only if no bound for any ``|Lambda|`` decides (None: not known yet, checked later)."""
        if E is not None:
            self._E = E
        if not self.enabled or what in self.checked or self.warned:
            return
        self.checked.add(what)
        bound = warn_rtol(self.pt.lqr.dtype)
        if ((self._sizes is None and self.relative(what, "bounds") <= bound)
                or (what == "hessian" and self.relative(what, "free") <= bound)):  # for any |Lambda|
            return
        lam = lam_norm() if callable(lam_norm) else (0.0 if lam_norm is None else lam_norm)
        if lam is None:
            self.checked.discard(what)
            return
        if self.relative(what, "free", lam) <= bound or (est := self.estimates(lam_norm=lam))[what] <= bound:
            return
        self.warned = True
        over = ", ".join(f"{_NAMES[k]} {est[k]:.2g}" for k in _NAMES if est[k] > bound)
        warnings.warn(f"ill-conditioned problem: at this K the estimated relative errors in {self.pt.lqr.dtype} are: "
                      f"{over} (bound {bound:g}; first-order estimates with the Stein condition {est['condition']:.3g}"
                      " and the actual right-hand sides, relative to the size of the terms that cancel; the contract "
                      "is stated in lqrlib.IllConditionedWarning)", IllConditionedWarning,
                      stacklevel=_user_stacklevel())

    def check_solve(self, X, adjoint):
        """Warn once if the solve for ``X`` (P: ``adjoint``, Sigma) may miss the bound ``error_factor kappa |W| eps``
        (``W = T^{-1}(I)``; first the free bound, then ``|X|_F / lmin(Q or Sigma_eff)``), in user or balanced units."""
        if not self.enabled or self.warned:
            return
        pt, w, eps, bound = self.pt, self.pt.lqr._weights, _finfo(self.pt.lqr.dtype)[0], warn_rtol(self.pt.lqr.dtype)
        kappa = _kappa(pt.lqr.gamma, _norm(pt.Acl), w.nB, _norm(pt.K))  # a huge K along B's null space: fl(A - BK)
        if pt.stein.free_estimate() * kappa <= bound:
            return
        f = pt.stein.error_factor * eps * kappa
        lo = w.q if adjoint else w.sm
        if (lo > 0 and f * _norm(X) / lo <= bound) or (est := f * pt.stein.conditions()[adjoint]) <= bound:
            return
        d, sb = self._balanced_stein
        fb = sb.error_factor * eps * _kappa(pt.lqr.gamma, _norm(sb.A), _norm(pt.lqr.B / d[:, None]), _norm(pt.K * d))
        if fb * sb.conditions()[adjoint] <= bound:
            return
        self.warned = True
        stein_warning(pt.stein.conditions()[adjoint], est, bound, pt.stein)

    @functools.cached_property
    def _balanced_stein(self):
        """``(d, SteinSolver)``: the powers of two of :func:`balancing` and the balanced closed loop's solver."""
        d = torch.as_tensor(balancing(self.pt.Acl), dtype=self.pt.lqr.dtype, device=self.pt.lqr.device)
        Ab = _plain(self.pt.Acl) * d[None, :] / d[:, None]
        return d, SteinSolver(Ab, self.pt.lqr.gamma, warn=False, radius=self.pt.discounted_radius)

    def balanced(self):
        """The :class:`PointAccuracy` of this point in the coordinates ``x = D y`` of :func:`balancing` (``Acl``):
        the errors do not change with the units of the states (exactly, for powers of two), the estimates do."""
        if self._balanced is None:
            pt, s = self.pt, self.pt.lqr
            d = self._balanced_stein[0]
            inv, Dy = 1 / d, lambda X: X * d[None, :]  # Dy: X D

            def sim(X, a, b):  # diag(a) X diag(b)
                return a[:, None] * _plain(X) * b[None, :]

            lqr = SimpleNamespace(A=sim(s.A, inv, d), B=inv[:, None] * s.B, Q=sim(s.Q, d, d), R=s.R,
                                  Sigma_eff=sim(s.Sigma_eff, inv, inv), gamma=s.gamma, n=s.n, m=s.m, dtype=s.dtype,
                                  device=s.device, check_accuracy=True)
            lqr._weights = Weights(lqr)
            Acl = sim(pt.Acl, inv, d)
            self._balanced = PointAccuracy(SimpleNamespace(
                lqr=lqr, K=Dy(_plain(pt.K)), Acl=Acl, P=sim(pt.P, d, d), Sigma=sim(pt.Sigma, inv, inv),
                E=Dy(_plain(self._residual())), G=_plain(pt.G), stein=self._balanced_stein[1]))
            self._balanced._balanced = self._balanced  # not balanced again
        return self._balanced

    def check_hvp(self, V, HV):
        """:meth:`check` of the Hessian from products ``HV = (H + gamma Lambda) V`` (``(..., m, n)``), on the
        Hessian's scale: ``|Lambda|_F`` (formed once, for ``mn <= HVP_LAMBDA_SIZE``), else ``|Lambda V| / |V|`` over
        the batch, a lower bound (conservative); zero ``V`` is not checked."""
        if not self.enabled or "hessian" in self.checked or self.warned:
            return
        pt = self.pt

        def lam_norm():
            if pt.lqr.m * pt.lqr.n <= HVP_LAMBDA_SIZE:
                return _norm(pt.transition_term)
            with torch.no_grad():
                nV, nL = torch.stack((_vn(V), _vn(HV - 2 * (pt.G @ V @ pt.Sigma)))).tolist()
            return None if nV == 0 else nL / (pt.lqr.gamma * nV)

        self.check("hessian", lam_norm=lam_norm)


def balancing(A):
    """Powers of two ``d`` that balance ``diag(d)^{-1} A diag(d)`` (LAPACK's gebal, no permutation), a numpy array;
    the same (to its tolerance) for every ``T^{-1} A T``, ``T`` diagonal."""
    return scipy.linalg.matrix_balance(_np64(A), permute=False, separate=True)[1][0]


def row_scaling(lqr):
    """Powers of two ``t_i`` that equalize the rows of B (1 for a zero row): ``x = diag(t) x~`` is exact in floats."""
    r = np.abs(lqr.B.detach().cpu().numpy()).max(axis=1)
    return np.where(r > 0, np.exp2(np.round(np.log2(np.where(r > 0, r, 1.0)))), 1.0)


def gain_forward_error(lqr, K, P):
    """Estimated relative forward error ``|dK| / |K|`` of a Riccati gain ``K`` with value matrix ``P``.

    The residual cannot judge a slow ``K*``: a rounding ``eps D Z D`` (``D = diag(P_ii)^(1/2)``) moves P by
    ``T*^{-1}(eps D Z D)`` (``T*``, the Stein operator at K*, is the Riccati map's derivative) and K by ``dK =
    G^{-1} gamma B' dP (A - B K*)``; ``Z``: three random symmetric samples, fixed seed (statistical condition
    estimation, Kenney and Laub 1994). Returns ``ESTIMATE_FACTOR max |dK| / max(|K|, |G^{-1} gamma B' P A|)``;
    with rows of B ``2^10`` apart, the smaller of it and its value after :func:`row_scaling`.
    """
    t, A, B, K, P = row_scaling(lqr), lqr.A, lqr.B, K.detach(), P.detach()
    est = _gain_error(lqr, A, B, K, P)
    if t.max() / t.min() >= 2.0**10:  # issue 16, case 5
        tt = torch.as_tensor(t, dtype=lqr.dtype, device=lqr.device)
        scaled = A * tt[None, :] / tt[:, None], B / tt[:, None], K * tt[None, :], P * tt[:, None] * tt[None, :]
        est = min(est, _gain_error(lqr, *scaled))
    return est


def _gain_error(lqr, A, B, K, P, samples=3):
    g, n, (eps, tiny) = lqr.gamma, lqr.n, _finfo(lqr.dtype)
    Acl = A - B @ K
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IllConditionedWarning)
            stein = SteinSolver(Acl, g, warn=False)
    except NotStabilizingError:  # the closed loop is not known to be stable in these coordinates
        return math.inf
    gen = torch.Generator(device="cpu").manual_seed(0)
    Z = torch.randn(samples, n, n, generator=gen, dtype=torch.float64).to(dtype=lqr.dtype, device=lqr.device)
    Z = (Z + Z.mT) / torch.linalg.matrix_norm(Z + Z.mT, 2)[:, None, None]
    d = torch.sqrt(torch.diagonal(P).abs().clamp(min=tiny))
    with torch.no_grad():
        dP = stein.solve_adjoint(d[:, None] * Z * d[None, :])
    G = lqr.R + g * B.mT @ P @ B
    dK = torch.linalg.solve(G, g * B.mT @ dP @ Acl)
    size = max(_n2(K), _n2(torch.linalg.solve(G, g * B.mT @ P @ A)), tiny)
    return ESTIMATE_FACTOR * eps * max(_n2(x) for x in dK) / size


def _gain_error_free(lqr, K, P, q=None):
    """An upper bound of :func:`_gain_error` without a solve, for ``0 < q <= lmin(Q + K'RK)`` (the default):
    ``|B' dP Acl| <= eps max_i P_ii (tr(B'PB) tr(Acl'P Acl))^{1/2} / q``, ``G >= R``, and at a Riccati gain
    ``tr(Acl'P Acl) <= (tr P - tr Q) / gamma`` plus ``eps^(1/2) tr P`` (more than its accepted residual)."""
    g, w, (eps, tiny) = lqr.gamma, lqr._weights, _finfo(lqr.dtype)
    K, P = _plain(K), _plain(P)
    terms = [P.trace(), P.diagonal().abs().max(), _dot(lqr.B, P @ lqr.B), _vn(K)]  # one pass, one transfer
    if q is None:
        terms += [*torch.linalg.eigvalsh(lqr.Q + K.mT @ lqr.R @ K)[[0, -1]]]  # lmin, lmax
    v = torch.stack(terms).tolist()
    trP, dmax, tBPB, nK = v[:4]
    if q is None:
        q = _floor(v[4], v[5], lqr.n, eps)
    if not (q > 0 and w.rmin > 0):
        return math.inf
    tAPA = max(trP - w.trQ + math.sqrt(eps) * abs(trP), 0.0) / g
    return ESTIMATE_FACTOR * g * eps * dmax / q * math.sqrt(max(tBPB, 0.0) * tAPA) / w.rmin / max(nK, tiny)


def check_optimal_gain(lqr, K, P, how="optimal_gain"):
    """Warn (:class:`lqrlib.IllConditionedWarning`) if :func:`gain_forward_error` exceeds the bound."""
    if not lqr.check_accuracy:
        return
    bound = warn_rtol(lqr.dtype)
    # lmin(Q + K'RK), not lmin(Q): a nearly singular Q (the pendulum's) is seen through K
    if _gain_error_free(lqr, K, P) <= bound or (est := gain_forward_error(lqr, K, P)) <= bound:
        return
    warnings.warn(f"ill-conditioned problem: {how} returned K* with an estimated relative forward error up to about "
                  f"{est:.2g} in {lqr.dtype} (bound {bound:g}), although its Riccati residual is small: the Riccati "
                  "equation is ill-conditioned at K* (the Stein operator of the closed loop at K*, whose spectral "
                  f"radius rho(sqrt(gamma) (A - B K*)) is {lqr.discounted_radius(K):.12g}, amplifies the rounding of "
                  "P); the contract is stated in lqrlib.IllConditionedWarning", IllConditionedWarning,
                  stacklevel=_user_stacklevel())
