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
        x = self._get()
        self.live = torch.ones(self.B, dtype=torch.bool) if active is None else torch.as_tensor(active)[self.gid]
        f, g = self._eval(closure, x)
        st = _State(x, f, g, self.m)
        st.done = ~(torch.isfinite(f) & (self._amax(g.abs().amax(1)) > self.tol_grad))
        if active is not None:
            st.done |= ~torch.as_tensor(active, dtype=torch.bool)
        self._start(st, ~st.done)
        while not bool(st.done.all()):
            on = ~st.done
            self.live = on[self.gid]
            ft, gt = self._eval(closure, torch.where(self.live[:, None], st.x + st.t[self.gid, None] * st.d, st.x))
            st.n_eval[on] += 1
            st.trials[on] += 1
            self._accept(st, *self._search(st, on, ft, gt))
        self._set(st.x)
        self.live = torch.zeros(self.B, dtype=torch.bool)
        return st.f

    def _direction(self, st: _State, sel: torch.Tensor) -> torch.Tensor:
        """The L-BFGS direction ``-H g`` ``(B, D)`` of the problems ``sel``, H in the compact form of
        Byrd, Nocedal & Schnabel (1994, eq. 3.1; the two-loop recursion's product in a few batched
        matrix operations instead of 2K dependent ones)."""
        gid, g, gamma = self.gid, st.g, st.gamma
        K = int(st.count[sel].max()) if bool(sel.any()) else 0
        if K == 0:
            return -g * gamma[gid, None]
        j = (st.ptr[:, None] - K + torch.arange(K)) % self.m           # (G, K) slots, oldest first
        have = st.count[:, None] > (K - 1 - torch.arange(K))           # (G, K): a stored pair
        w = have[gid].to(g.dtype)[..., None]
        rows = torch.arange(self.B)[:, None]
        Sk, Yk = st.S[rows, j[gid]] * w, st.Y[rows, j[gid]] * w        # (B, K, D), 0: no pair

        def per_problem(v):  # (B, ...) -> (G, ...) sums over each problem's rows
            return v if self._rowwise else v.new_zeros(self.G, *v.shape[1:]).index_add_(0, gid, v)

        SY = per_problem(Sk @ Yk.mT)                                   # (G, K, K): s_i . y_j
        YY = per_problem(Yk @ Yk.mT)
        a = per_problem((Sk @ g[..., None])[..., 0])                   # (G, K): S^T g
        b = per_problem((Yk @ g[..., None])[..., 0]) * gamma[:, None]
        R = torch.triu(SY) + torch.diag_embed((~have).to(g.dtype))     # upper R of S^T Y, 1 where no pair
        Dg = torch.diagonal(SY, dim1=-2, dim2=-1)
        u = torch.linalg.solve_triangular(R, a[..., None], upper=True)                     # R^-1 S^T g
        v = Dg[..., None] * u + gamma[:, None, None] * (YY @ u) - b[..., None]
        top = torch.linalg.solve_triangular(R.mT, v, upper=False)[..., 0]                  # R^-T (...)
        Hg = (g * gamma[gid, None] + (Sk.mT @ top[gid, :, None])[..., 0]
              - gamma[gid, None] * (Yk.mT @ u[gid])[..., 0])
        return -Hg

    def _start(self, st: _State, sel: torch.Tensor) -> None:
        """Begin the next iteration of the problems ``sel`` at their current point: direction, first
        trial step, a fresh line search."""
        gid, g = self.gid, st.g
        st.n_iter[sel] += 1
        new = self._direction(st, sel)
        dd = self._dot(g, new)
        restart = sel & ~(dd < 0)  # not a descent direction: steepest descent, history dropped
        if bool(restart.any()):
            rr = restart[gid]
            new[rr] = -g[rr]
            st.count[restart] = 0
            st.gamma[restart] = 1.0
            dd = torch.where(restart, self._dot(g, new), dd)
        rs = sel[gid]
        st.d = torch.where(rs[:, None], new, st.d)
        st.gtd = torch.where(sel, dd, st.gtd)
        first = self.lr * torch.clamp(1.0 / self._sum(g.abs().sum(1)).clamp_min(1e-30), max=1.0)
        st.t = torch.where(sel, torch.where(st.n_iter == 1, first, torch.full_like(st.t, self.lr)), st.t)
        st.dnorm = torch.where(sel, self._amax(st.d.abs().amax(1)), st.dnorm)
        st.phase[sel], st.trials[sel], st.insuf[sel] = 0, 0, False
        st.p_t[sel], st.p_f[sel], st.p_gtd[sel] = 0.0, st.f[sel], st.gtd[sel]
        st.p_g[rs] = g[rs]
        st.done[sel & (st.gtd > -self.tol_change)] = True  # no descent left along d

    def _search(self, st: _State, on: torch.Tensor, ft: torch.Tensor, gt: torch.Tensor):
        """One step of every running line search after its trial ``(ft (G,), gt (B, D))``: the
        strong-Wolfe tests, bracketing by extrapolation (Nocedal & Wright Alg. 3.5) or the zoom's
        bracket update (Alg. 3.6), and the next trial step in ``st.t``. Returns the problems whose
        search ended with the step, loss and gradient they accept (``(G,)``, ``(G,)``, ``(B, D)``)."""
        gid, t, f = self.gid, st.t, st.f
        gtdt = torch.where(torch.isfinite(ft), self._dot(gt, st.d), torch.full_like(ft, float("nan")))
        sufficient = ft <= f + self.c1 * t * st.gtd
        curvature = gtdt.abs() <= -self.c2 * st.gtd
        # bracketing: accept, bracket (zoom) or extrapolate
        br = on & (st.phase == 0)
        z_a = br & (~sufficient | ((st.trials > 1) & (ft >= st.p_f)))  # minimum between previous and t
        acc_now = br & ~z_a & curvature
        z_c = br & ~z_a & ~acc_now & (gtdt >= 0)                        # minimum between t and previous
        ext = br & ~z_a & ~acc_now & ~z_c
        # zoom: shrink the bracket around the trial
        zm = on & (st.phase == 1)
        to_hi = zm & (~sufficient | (ft >= st.lo_f))
        keep = zm & ~to_hi
        acc_now |= keep & curvature
        flip = keep & ~curvature & (gtdt * (st.hi_t - st.lo_t) >= 0)
        st.hi_t = torch.where(flip, st.lo_t, torch.where(to_hi, t, st.hi_t))
        st.hi_f = torch.where(flip, st.lo_f, torch.where(to_hi, ft, st.hi_f))
        st.hi_gtd = torch.where(flip, st.lo_gtd, torch.where(to_hi, gtdt, st.hi_gtd))
        to_lo = keep & ~curvature
        # entering the zoom
        st.hi_t = torch.where(z_a, t, torch.where(z_c, st.p_t, st.hi_t))
        st.hi_f = torch.where(z_a, ft, torch.where(z_c, st.p_f, st.hi_f))
        st.hi_gtd = torch.where(z_a, gtdt, torch.where(z_c, st.p_gtd, st.hi_gtd))
        from_prev, from_trial = z_a, z_c | to_lo
        st.lo_t = torch.where(from_prev, st.p_t, torch.where(from_trial, t, st.lo_t))
        st.lo_f = torch.where(from_prev, st.p_f, torch.where(from_trial, ft, st.lo_f))
        st.lo_gtd = torch.where(from_prev, st.p_gtd, torch.where(from_trial, gtdt, st.lo_gtd))
        st.lo_g = torch.where(from_prev[gid, None], st.p_g, torch.where(from_trial[gid, None], gt, st.lo_g))
        st.insuf[z_a | z_c] = False
        st.phase[z_a | z_c] = 1
        # extrapolation, or the best point seen when the search is out of trials
        ext_out = ext & (st.trials >= self.max_ls)
        ext = ext & ~ext_out
        t_ext = _cubic_min(st.p_t, st.p_f, st.p_gtd, t, ft, gtdt, t + 0.01 * (t - st.p_t), 10.0 * t)
        st.p_t = torch.where(ext, t, st.p_t)
        st.p_f = torch.where(ext, ft, st.p_f)
        st.p_gtd = torch.where(ext, gtdt, st.p_gtd)
        st.p_g = torch.where(ext[gid, None], gt, st.p_g)
        t_next = torch.where(ext, t_ext, t)
        # the zoom's next trial, or its low end when the bracket or the trials are exhausted
        zn = on & (st.phase == 1) & ~acc_now
        acc_lo = zn & (((st.hi_t - st.lo_t).abs() * st.dnorm < self.tol_change) | (st.trials >= self.max_ls))
        zn = zn & ~acc_lo
        a, b = torch.minimum(st.lo_t, st.hi_t), torch.maximum(st.lo_t, st.hi_t)
        tz = _cubic_min(st.lo_t, st.lo_f, st.lo_gtd, st.hi_t, st.hi_f, st.hi_gtd, a, b)
        eps = 0.1 * (b - a)
        near = torch.minimum(b - tz, tz - a) < eps
        forced = near & (st.insuf | (tz >= b) | (tz <= a))
        tz = torch.where(forced, torch.where((tz - b).abs() < (tz - a).abs(), b - eps, a + eps), tz)
        st.insuf = torch.where(zn, near & ~forced, st.insuf)
        st.t = torch.where(zn, tz, t_next)
        # the accepted steps: the trial itself, the zoom's low end, or (out of trials) the better
        # of the trial and the start
        take_trial = acc_now | (ext_out & (ft < f))
        take_none = ext_out & ~(ft < f)
        accepted = take_trial | acc_lo | take_none
        t_acc = torch.where(take_trial, t, torch.where(acc_lo, st.lo_t, torch.zeros_like(t)))
        f_acc = torch.where(take_trial, ft, torch.where(acc_lo, st.lo_f, f))
        g_acc = torch.where(take_trial[gid, None], gt, torch.where(acc_lo[gid, None], st.lo_g, st.g))
        return accepted, t_acc, f_acc, g_acc

    def _accept(self, st: _State, accepted: torch.Tensor, t_acc: torch.Tensor, f_acc: torch.Tensor,
                g_acc: torch.Tensor) -> None:
        """Move the problems ``accepted`` to their accepted points, store the curvature pair, stop
        those at a budget or a stopping test and start the next iteration of the others."""
        if not bool(accepted.any()):
            return
        gid = self.gid
        ar = accepted[gid]
        s = t_acc[gid, None] * st.d
        y = g_acc - st.g
        sy, yy = self._dot(s, y), self._dot(y, y)
        store = accepted & (sy > 1e-10)
        if bool(store.any()):
            sr = store[gid]
            slot = st.ptr[gid]
            rows = torch.arange(self.B)
            st.S[rows[sr], slot[sr]] = s[sr]
            st.Y[rows[sr], slot[sr]] = y[sr]
            st.rho[torch.arange(self.G)[store], st.ptr[store]] = 1.0 / sy[store]
            st.gamma[store] = sy[store] / yy[store]
            st.ptr[store] = (st.ptr[store] + 1) % self.m
            st.count[store] = torch.clamp(st.count[store] + 1, max=self.m)
        step_small = self._amax(s.abs().amax(1)) <= self.tol_change
        df = (f_acc - st.f).abs()
        st.x = torch.where(ar[:, None], st.x + s, st.x)
        st.f = torch.where(accepted, f_acc, st.f)
        st.g = torch.where(ar[:, None], g_acc, st.g)
        self.iterations += accepted.long()
        finish = accepted & ((st.n_iter >= self.max_iter) | (st.n_eval >= self.max_eval)
                             | (self._amax(st.g.abs().amax(1)) <= self.tol_grad) | step_small
                             | (df < self.tol_change))
        st.done |= finish
        nxt = accepted & ~finish
        if bool(nxt.any()):
            self._start(st, nxt)


class _State:
    """The per-problem state of one :meth:`BatchedLBFGS.step`: the point, loss and gradient, the
    curvature pairs (a ring of ``m`` slots per problem), the direction and the line search's
    bookkeeping (previous trial, bracket ends, counters). Rows ``(B, ...)``, problems ``(G, ...)``."""

    def __init__(self, x: torch.Tensor, f: torch.Tensor, g: torch.Tensor, m: int):
        B, D, G = x.shape[0], x.shape[1], f.shape[0]
        z = f.new_zeros(G)
        self.x, self.f, self.g = x, f, g
        self.done = torch.zeros(G, dtype=torch.bool)
        self.S, self.Y = x.new_zeros(B, m, D), x.new_zeros(B, m, D)
        self.rho = x.new_zeros(G, m)
        self.count = torch.zeros(G, dtype=torch.long)  # stored pairs
        self.ptr = torch.zeros(G, dtype=torch.long)    # ring slot of the next pair
        self.gamma = x.new_ones(G)
        self.n_iter = torch.zeros(G, dtype=torch.long)
        self.n_eval = torch.ones(G, dtype=torch.long)
        self.d = torch.zeros_like(x)
        self.gtd, self.t, self.dnorm = z.clone(), z.clone(), z.clone()
        self.phase = torch.zeros(G, dtype=torch.long)  # 0: bracketing, 1: zoom
        self.trials = torch.zeros(G, dtype=torch.long)
        self.p_t, self.p_f, self.p_gtd, self.p_g = z.clone(), f.clone(), z.clone(), g.clone()  # previous trial
        self.lo_t, self.lo_f, self.lo_gtd, self.lo_g = z.clone(), f.clone(), z.clone(), g.clone()
        self.hi_t, self.hi_f, self.hi_gtd = z.clone(), f.clone(), z.clone()
        self.insuf = torch.zeros(G, dtype=torch.bool)
