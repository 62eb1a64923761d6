"""L-BFGS over a batch of independent problems: each its own curvature, line search and stops.

The fits batch many independent problems (one frame of one sign, or one window of frames) to use
the CPU well. ``torch.optim.LBFGS`` over the *sum* of their losses couples them: the curvature
pairs (s, y) mix every problem's variables and one line search picks one step length for all, so
a problem's result depends on which others share its batch. :class:`BatchedLBFGS` runs G
separate L-BFGS problems in one set of tensor operations, each with its own history (two-loop
recursion, Nocedal & Wright, *Numerical Optimization*, 2nd ed., Algorithm 7.4), its own
strong-Wolfe line search (ibid., Algorithms 3.5 and 3.6: bracketing by cubic extrapolation, then
zoom by safeguarded cubic interpolation) and its own stopping tests, with the budgets of
``torch.optim.LBFGS`` (``max_iter`` iterations, ``max_eval`` evaluations).

The problems run asynchronously: at every evaluation of the closure each unfinished problem
evaluates its own next trial point, whether that is a line-search step or the first step of its
next iteration. So every evaluation serves every unfinished problem, and the sequence of points a
problem visits depends only on its own losses and gradients. A problem's result is therefore the
same whatever batch it is fitted in (tested), up to the floating-point reduction order of the
batched closure.
"""
from __future__ import annotations

import torch

__all__ = ["BatchedLBFGS"]


def _cubic_min(x1, f1, g1, x2, f2, g2, lo, hi):
    """Minimiser of the cubic through ``(x1, f1)`` and ``(x2, f2)`` with slopes ``g1``, ``g2``,
    clamped to ``[lo, hi]`` (Nocedal & Wright eq. 3.59); the middle of ``[lo, hi]`` where the cubic
    has no minimiser or an input is not finite. All arguments ``(G,)``."""
    d1 = g1 + g2 - 3.0 * (f1 - f2) / (x1 - x2)
    disc = d1 * d1 - g1 * g2
    d2 = torch.sign(x2 - x1) * disc.clamp_min(0.0).sqrt()
    xm = x2 - (x2 - x1) * (g2 + d2 - d1) / (g2 - g1 + 2.0 * d2)
    ok = torch.isfinite(xm) & (disc >= 0)
    return torch.where(ok, torch.minimum(torch.maximum(xm, lo), hi), 0.5 * (lo + hi))


class BatchedLBFGS:
    """Minimise G independent problems; the rows of ``params`` belong to the problems ``groups``.

    Parameters
    ----------
    params : list of tensors, each ``(B, ...)`` with ``requires_grad``; row ``i`` of every tensor
        holds variables of problem ``groups[i]``.
    groups : ``(B,)`` ints, optional: the problem of every row (rows of one problem may be coupled
        by the loss, e.g. the frames of a window). Default: every row its own problem.
    lr : the first trial step of every line search (the very first iteration, without curvature,
        tries ``lr * min(1, 1 / ||g||_1)`` as ``torch.optim.LBFGS`` does).
    max_iter, max_eval : iterations and closure evaluations per problem and call of :meth:`step`
        (``max_eval`` default ``max_iter * 5 // 4``, torch's).
    tolerance_grad : a problem stops when ``max |g| <= tolerance_grad``.
    tolerance_change : a problem stops when its step, its loss change or its bracket is below this.
    history_size : curvature pairs kept per problem.
    c1, c2, max_ls : the strong-Wolfe constants (sufficient decrease, curvature) and the most trial
        points of one line search.

    ``closure()`` must zero the gradients, evaluate, backpropagate the sum of the per-row losses and
    return the per-row losses ``(B,)``; a problem's loss is the sum of its rows' (non-finite: a
    failed trial point). While it runs, :attr:`live` ``(B,)`` says which rows belong to a problem
    that is still iterating (the others sit at their final point).
    """

    def __init__(self, params, groups=None, lr: float = 1.0, max_iter: int = 20, max_eval: int | None = None,
                 tolerance_grad: float = 1e-7, tolerance_change: float = 1e-9, history_size: int = 100,
                 c1: float = 1e-4, c2: float = 0.9, max_ls: int = 25):
        self.params = list(params)
        if not self.params:
            raise ValueError("BatchedLBFGS: no parameters")
        sizes = {p.shape[0] for p in self.params}
        if len(sizes) != 1:
            raise ValueError(f"BatchedLBFGS: every parameter needs the same leading batch size, got {sorted(sizes)}")
        self.B = sizes.pop()
        if groups is None:
            self.gid = torch.arange(self.B)
        else:
            groups = torch.as_tensor(groups).reshape(-1)
            if groups.numel() != self.B:
                raise ValueError(f"BatchedLBFGS: groups has {groups.numel()} entries for a batch of {self.B} rows")
            self.gid = torch.unique(groups, return_inverse=True)[1]
        self.G = int(self.gid.max()) + 1
        self._rowwise = bool(torch.equal(self.gid, torch.arange(self.B)))  # every row its own problem
        self.lr, self.max_iter = float(lr), int(max_iter)
        self.max_eval = int(max_eval) if max_eval is not None else self.max_iter * 5 // 4
        self.tol_grad, self.tol_change = float(tolerance_grad), float(tolerance_change)
        self.m, self.c1, self.c2, self.max_ls = int(history_size), float(c1), float(c2), int(max_ls)
        self.evaluations = 0
        self.iterations = torch.zeros(self.G, dtype=torch.long)
        self.live = torch.ones(self.B, dtype=torch.bool)

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    # -- per-problem reductions of per-row values ------------------------------------------------
    def _sum(self, v: torch.Tensor) -> torch.Tensor:
        """(B,) -> (G,) sums."""
        return v if self._rowwise else v.new_zeros(self.G).index_add_(0, self.gid, v)

    def _dot(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """(B, D), (B, D) -> (G,) inner products of the problems' variable vectors."""
        return self._sum((a * b).sum(1))

    def _amax(self, v: torch.Tensor) -> torch.Tensor:
        """(B,) -> (G,) maxima."""
        return v if self._rowwise else v.new_zeros(self.G).scatter_reduce_(0, self.gid, v, "amax", include_self=False)

    # -- flat views ------------------------------------------------------------------------------
    def _get(self) -> torch.Tensor:
        return torch.cat([p.detach().reshape(self.B, -1) for p in self.params], 1)

    def _set(self, x: torch.Tensor) -> None:
        i = 0
        with torch.no_grad():
            for p in self.params:
                n = p[0].numel()
                p.copy_(x[:, i:i + n].reshape(p.shape))
                i += n

    def _grad(self) -> torch.Tensor:
        return torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).detach().reshape(self.B, -1)
                          for p in self.params], 1)

    def _eval(self, closure, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Losses ``(G,)`` (non-finite -> inf) and gradients ``(B, D)`` at the rows' points ``x``."""
        self._set(x)
        with torch.enable_grad():
            f = closure()
        self.evaluations += 1
        f = torch.as_tensor(f).detach().reshape(-1)
        if f.numel() != self.B:
            raise ValueError(f"BatchedLBFGS: the closure returned {f.numel()} losses for a batch of {self.B}; "
                             "return the per-row losses (B,)")
        fg = self._sum(f.to(x.dtype))
        fg = torch.where(torch.isfinite(fg), fg, torch.full_like(fg, float("inf")))
        return fg, torch.nan_to_num(self._grad(), nan=0.0, posinf=0.0, neginf=0.0)

    # -- one call: up to max_iter iterations per problem --------------------------------------------
    @torch.no_grad()
    def step(self, closure, active: torch.Tensor | None = None) -> torch.Tensor:
        """Run every problem (or those of ``active``, ``(G,)`` bool) until its budget or a stopping
        test ends it; leaves the parameters at each problem's best point and returns its loss ``(G,)``."""
        B, G, m, gid = self.B, self.G, self.m, self.gid
        rows = torch.arange(B)
        gr = torch.arange(G)
        x = self._get()
        self.live = torch.ones(B, dtype=torch.bool) if active is None else torch.as_tensor(active)[gid]
        f, g = self._eval(closure, x)
        done = ~(torch.isfinite(f) & (self._amax(g.abs().amax(1)) > self.tol_grad))
        if active is not None:
            done |= ~torch.as_tensor(active, dtype=torch.bool)
        z = f.new_zeros(G)
        S, Y = x.new_zeros(B, m, x.shape[1]), x.new_zeros(B, m, x.shape[1])
        rho = x.new_zeros(G, m)
        count = torch.zeros(G, dtype=torch.long)  # stored pairs
        ptr = torch.zeros(G, dtype=torch.long)    # ring slot of the next pair
        gamma = x.new_ones(G)
        n_iter = torch.zeros(G, dtype=torch.long)
        n_eval = torch.ones(G, dtype=torch.long)
        d = torch.zeros_like(x)
        gtd, t, dnorm = z.clone(), z.clone(), z.clone()
        phase = torch.zeros(G, dtype=torch.long)  # 0: bracketing, 1: zoom
        trials = torch.zeros(G, dtype=torch.long)
        p_t, p_f, p_gtd, p_g = z.clone(), f.clone(), z.clone(), g.clone()   # previous trial (bracketing)
        lo_t, lo_f, lo_gtd, lo_g = z.clone(), f.clone(), z.clone(), g.clone()
        hi_t, hi_f, hi_gtd = z.clone(), f.clone(), z.clone()
        insuf = torch.zeros(G, dtype=torch.bool)

        def direction(sel):
            """The L-BFGS direction ``-H g`` of the problems ``sel``, H in the compact form of Byrd,
            Nocedal & Schnabel (1994, eq. 3.1; the two-loop recursion's product in a few batched
            matrix operations instead of 2K dependent ones)."""
            K = int(count[sel].max()) if bool(sel.any()) else 0
            if K == 0:
                return -g * gamma[gid, None]
            j = (ptr[:, None] - K + torch.arange(K)) % m               # (G, K) slots, oldest first
            have = count[:, None] > (K - 1 - torch.arange(K))          # (G, K): a stored pair
            w = have[gid].to(x.dtype)[..., None]
            Sk, Yk = S[rows[:, None], j[gid]] * w, Y[rows[:, None], j[gid]] * w  # (B, K, D), 0: no pair

            def per_problem(v):  # (B, ...) -> (G, ...) sums over each problem's rows
                return v if self._rowwise else v.new_zeros(G, *v.shape[1:]).index_add_(0, gid, v)

            SY = per_problem(Sk @ Yk.mT)                               # (G, K, K): s_i . y_j
            YY = per_problem(Yk @ Yk.mT)
            a = per_problem((Sk @ g[..., None])[..., 0])               # (G, K): S^T g
            b = per_problem((Yk @ g[..., None])[..., 0]) * gamma[:, None]
            R = torch.triu(SY) + torch.diag_embed((~have).to(x.dtype))  # upper R of S^T Y, 1 where no pair
            Dg = torch.diagonal(SY, dim1=-2, dim2=-1)
            u = torch.linalg.solve_triangular(R, a[..., None], upper=True)                     # R^-1 S^T g
            v = Dg[..., None] * u + gamma[:, None, None] * (YY @ u) - b[..., None]
            top = torch.linalg.solve_triangular(R.mT, v, upper=False)[..., 0]                  # R^-T (...)
            Hg = (g * gamma[gid, None] + (Sk.mT @ top[gid, :, None])[..., 0]
                  - gamma[gid, None] * (Yk.mT @ u[gid])[..., 0])
            return -Hg

        def start(sel):
            """Begin the next iteration of the problems ``sel`` at their current point."""
            nonlocal d
            n_iter[sel] += 1
            new = direction(sel)
            dd = self._dot(g, new)
            restart = sel & ~(dd < 0)  # not a descent direction: steepest descent, history dropped
            if bool(restart.any()):
                rr = restart[gid]
                new[rr] = -g[rr]
                count[restart] = 0
                gamma[restart] = 1.0
                dd = torch.where(restart, self._dot(g, new), dd)
            rs = sel[gid]
            d = torch.where(rs[:, None], new, d)
            gtd.copy_(torch.where(sel, dd, gtd))
            first = self.lr * torch.clamp(1.0 / self._sum(g.abs().sum(1)).clamp_min(1e-30), max=1.0)
            t.copy_(torch.where(sel, torch.where(n_iter == 1, first, torch.full_like(t, self.lr)), t))
            dnorm.copy_(torch.where(sel, self._amax(d.abs().amax(1)), dnorm))
            phase[sel], trials[sel], insuf[sel] = 0, 0, False
            p_t[sel], p_f[sel], p_gtd[sel] = 0.0, f[sel], gtd[sel]
            p_g[rs] = g[rs]
            done[sel & (gtd > -self.tol_change)] = True  # no descent left along d

        start(~done)
        while not bool(done.all()):
            on = ~done
            self.live = on[gid]
            xt = torch.where(self.live[:, None], x + t[gid, None] * d, x)
            ft, gt = self._eval(closure, xt)
            n_eval[on] += 1
            trials[on] += 1
            gtdt = torch.where(torch.isfinite(ft), self._dot(gt, d), torch.full_like(ft, float("nan")))
            sufficient = ft <= f + self.c1 * t * gtd
            curvature = gtdt.abs() <= -self.c2 * gtd
            # bracketing: accept, bracket (zoom) or extrapolate
            br = on & (phase == 0)
            z_a = br & (~sufficient | ((trials > 1) & (ft >= p_f)))     # minimum between previous and t
            acc_now = br & ~z_a & curvature
            z_c = br & ~z_a & ~acc_now & (gtdt >= 0)                      # minimum between t and previous
            ext = br & ~z_a & ~acc_now & ~z_c
            # zoom: shrink the bracket around the trial
            zm = on & (phase == 1)
            to_hi = zm & (~sufficient | (ft >= lo_f))
            keep = zm & ~to_hi
            acc_now |= keep & curvature
            flip = keep & ~curvature & (gtdt * (hi_t - lo_t) >= 0)
            hi_t.copy_(torch.where(flip, lo_t, torch.where(to_hi, t, hi_t)))
            hi_f.copy_(torch.where(flip, lo_f, torch.where(to_hi, ft, hi_f)))
            hi_gtd.copy_(torch.where(flip, lo_gtd, torch.where(to_hi, gtdt, hi_gtd)))
            to_lo = keep & ~curvature
            # entering the zoom
            hi_t.copy_(torch.where(z_a, t, torch.where(z_c, p_t, hi_t)))
            hi_f.copy_(torch.where(z_a, ft, torch.where(z_c, p_f, hi_f)))
            hi_gtd.copy_(torch.where(z_a, gtdt, torch.where(z_c, p_gtd, hi_gtd)))
            lo_from_prev = z_a
            lo_from_trial = z_c | to_lo
            lo_t.copy_(torch.where(lo_from_prev, p_t, torch.where(lo_from_trial, t, lo_t)))
            lo_f.copy_(torch.where(lo_from_prev, p_f, torch.where(lo_from_trial, ft, lo_f)))
            lo_gtd.copy_(torch.where(lo_from_prev, p_gtd, torch.where(lo_from_trial, gtdt, lo_gtd)))
            lo_g.copy_(torch.where(lo_from_prev[gid, None], p_g, torch.where(lo_from_trial[gid, None], gt, lo_g)))
            insuf[z_a | z_c] = False
            phase[z_a | z_c] = 1
            # extrapolation, or the best point seen when the search is out of trials
            ext_out = ext & (trials >= self.max_ls)
            ext = ext & ~ext_out
            t_ext = _cubic_min(p_t, p_f, p_gtd, t, ft, gtdt, t + 0.01 * (t - p_t), 10.0 * t)
            p_t.copy_(torch.where(ext, t, p_t))
            p_f.copy_(torch.where(ext, ft, p_f))
            p_gtd.copy_(torch.where(ext, gtdt, p_gtd))
            p_g.copy_(torch.where(ext[gid, None], gt, p_g))
            t_next = torch.where(ext, t_ext, t)
            # the zoom's next trial, or its low end when the bracket or the trials are exhausted
            zn = on & (phase == 1) & ~acc_now
            acc_lo = zn & (((hi_t - lo_t).abs() * dnorm < self.tol_change) | (trials >= self.max_ls))
            zn = zn & ~acc_lo
            a, b = torch.minimum(lo_t, hi_t), torch.maximum(lo_t, hi_t)
            tz = _cubic_min(lo_t, lo_f, lo_gtd, hi_t, hi_f, hi_gtd, a, b)
            eps = 0.1 * (b - a)
            near = torch.minimum(b - tz, tz - a) < eps
            forced = near & (insuf | (tz >= b) | (tz <= a))
            tz = torch.where(forced, torch.where((tz - b).abs() < (tz - a).abs(), b - eps, a + eps), tz)
            insuf.copy_(torch.where(zn, near & ~forced, insuf))
            t_next = torch.where(zn, tz, t_next)
            # the accepted steps: the trial itself, the zoom's low end, or (out of trials) the better
            # of the trial and the start
            ext_keep = ext_out & (ft < f)
            take_trial = acc_now | ext_keep
            take_lo = acc_lo
            take_none = ext_out & ~ext_keep
            accepted = take_trial | take_lo | take_none
            t_acc = torch.where(take_trial, t, torch.where(take_lo, lo_t, z))
            f_acc = torch.where(take_trial, ft, torch.where(take_lo, lo_f, f))
            g_acc = torch.where(take_trial[gid, None], gt, torch.where(take_lo[gid, None], lo_g, g))
            t.copy_(t_next)
            if bool(accepted.any()):
                ar = accepted[gid]
                s = t_acc[gid, None] * d
                y = g_acc - g
                sy, yy = self._dot(s, y), self._dot(y, y)
                store = accepted & (sy > 1e-10)
                if bool(store.any()):
                    sr = store[gid]
                    slot = ptr[gid]
                    S[rows[sr], slot[sr]] = s[sr]
                    Y[rows[sr], slot[sr]] = y[sr]
                    rho[gr[store], ptr[store]] = 1.0 / sy[store]
                    gamma[store] = sy[store] / yy[store]
                    ptr[store] = (ptr[store] + 1) % m
                    count[store] = torch.clamp(count[store] + 1, max=m)
                step_small = self._amax(s.abs().amax(1)) <= self.tol_change
                df = (f_acc - f).abs()
                x = torch.where(ar[:, None], x + s, x)
                f = torch.where(accepted, f_acc, f)
                g = torch.where(ar[:, None], g_acc, g)
                self.iterations += accepted.long()
                finish = accepted & ((n_iter >= self.max_iter) | (n_eval >= self.max_eval)
                                     | (self._amax(g.abs().amax(1)) <= self.tol_grad) | step_small
                                     | (df < self.tol_change))
                done |= finish
                nxt = accepted & ~finish
                if bool(nxt.any()):
                    start(nxt)
        self._set(x)
        self.live = torch.zeros(B, dtype=torch.bool)
        return f
