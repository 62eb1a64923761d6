"""L-BFGS over a batch of independent problems: each element its own curvature and step.

The fits batch many independent problems (one frame of one sign each) to use the CPU well.
``torch.optim.LBFGS`` over the *sum* of their losses couples them: the curvature pairs (s, y) mix
every element's variables, and one line search picks one step length for all, so an element's
result depends on which other elements share its batch, and a hard element can take the step of
the easy ones. :class:`BatchedLBFGS` runs B separate L-BFGS problems in one
set of tensor operations: per element its own history (two-loop recursion, Nocedal & Wright,
*Numerical Optimization*, 2nd ed., Algorithm 7.4), its own step length from a backtracking
(Armijo) line search (ibid., Algorithm 3.1), its own stopping tests. One evaluation of the
closure gives every element's loss and gradient (the gradient of the summed loss is the
per-element gradient, the problems being independent), so an iteration costs one batched
evaluation plus one per backtracking step that any element still needs.

The result of an element depends only on its own problem, whatever batch it is fitted in (tested).
It is the preset option ``lbfgs.optimizer: batched``, not the default: at the kit's budget of 30
iterations a stage the backtracking search (which can only shorten the trial step) gets less far
than torch's strong-Wolfe search (which can also lengthen it), so the summed fit is both better
and faster there (docs/decisions.md, "LBFGS: summed, not batched"). A per-element strong-Wolfe
search would remove the trade-off.
"""
from __future__ import annotations

import torch

__all__ = ["BatchedLBFGS"]


class BatchedLBFGS:
    """Minimise B independent problems whose variables are the rows of ``params``.

    Parameters
    ----------
    params : list of tensors, each ``(B, ...)`` with ``requires_grad``; row ``i`` of every tensor
        is element ``i``'s variables.
    lr : the first trial step of every line search (L-BFGS's natural step is 1; the very first
        iteration, without curvature, tries ``lr * min(1, 1 / ||g||_1)`` as torch's LBFGS does).
    max_iter : iterations per element and call of :meth:`step`.
    tolerance_grad : an element stops when ``max |g| <= tolerance_grad``.
    tolerance_change : an element stops when its step or its loss change is below this.
    history_size : curvature pairs kept per element.
    c1, backtrack, max_backtracks : Armijo constant, step shrink factor and the most shrinks per
        iteration (an element that finds no decrease keeps its point and restarts its history).

    ``closure()`` must zero the gradients, evaluate, backpropagate the sum of the per-element
    losses and return the per-element losses ``(B,)`` (non-finite entries are treated as a failed
    trial point).
    """

    def __init__(self, params, lr: float = 1.0, max_iter: int = 20, tolerance_grad: float = 1e-7,
                 tolerance_change: float = 1e-9, history_size: int = 100, c1: float = 1e-4,
                 backtrack: float = 0.5, max_backtracks: int = 12):
        self.params = [p for p in params]
        if not self.params:
            raise ValueError("BatchedLBFGS: no parameters")
        B = {p.shape[0] for p in self.params}
        if len(B) != 1:
            raise ValueError(f"BatchedLBFGS: every parameter needs the same leading batch size, got {sorted(B)}")
        self.B = B.pop()
        self.lr, self.max_iter = float(lr), int(max_iter)
        self.tol_grad, self.tol_change = float(tolerance_grad), float(tolerance_change)
        self.m, self.c1 = int(history_size), float(c1)
        self.backtrack, self.max_backtracks = float(backtrack), int(max_backtracks)
        self.evaluations = 0
        self.iterations = torch.zeros(self.B, dtype=torch.long)

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    # -- flat views ---------------------------------------------------------------------------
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

    def _eval(self, closure) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.enable_grad():
            f = closure()
        self.evaluations += 1
        f = torch.as_tensor(f).detach().reshape(-1)
        if f.numel() != self.B:
            raise ValueError(f"BatchedLBFGS: the closure returned {f.numel()} losses for a batch of {self.B}; "
                             "return the per-element losses (B,)")
        return f.clone(), self._grad().clone()

    # -- one call: up to max_iter iterations per element ----------------------------------------
    @torch.no_grad()
    def step(self, closure) -> torch.Tensor:
        """Run up to ``max_iter`` iterations for every element; returns the final per-element losses."""
        B, m = self.B, self.m
        x = self._get()
        D = x.shape[1]
        dt = x.dtype
        f, g = self._eval(closure)
        bad = ~torch.isfinite(f)
        g[bad] = 0.0
        S = x.new_zeros(B, m, D)
        Y = x.new_zeros(B, m, D)
        rho = x.new_zeros(B, m)
        valid = torch.zeros(B, m, dtype=torch.bool)
        slot = 0
        gamma = x.new_ones(B)
        has_curv = torch.zeros(B, dtype=torch.bool)
        active = torch.isfinite(f) & (g.abs().amax(1) > self.tol_grad)
        for _ in range(self.max_iter):
            if not bool(active.any()):
                break
            # two-loop recursion, per element over its valid pairs (newest first)
            q = -g
            order = [(slot - 1 - k) % m for k in range(m)]
            alphas = {}
            for j in order:
                vj = valid[:, j]
                if not bool(vj.any()):
                    continue
                a = rho[:, j] * (S[:, j] * q).sum(1) * vj
                alphas[j] = a
                q = q - a[:, None] * Y[:, j]
            d = q * gamma[:, None]
            for j in reversed(order):
                if j not in alphas:
                    continue
                vj = valid[:, j]
                bcoef = rho[:, j] * (Y[:, j] * d).sum(1) * vj
                d = d + S[:, j] * (alphas[j] - bcoef)[:, None]
            gd = (g * d).sum(1)
            restart = active & ~(gd < 0)  # not a descent direction: steepest descent, history dropped
            if bool(restart.any()):
                d[restart] = -g[restart]
                gd[restart] = -(g[restart] ** 2).sum(1)
                valid[restart] = False
                has_curv[restart] = False
                gamma[restart] = 1.0
            d[~active] = 0.0
            gd[~active] = 0.0
            t = torch.full((B,), self.lr, dtype=dt)
            first = active & ~has_curv
            if bool(first.any()):
                t[first] = self.lr * torch.clamp(1.0 / g[first].abs().sum(1).clamp_min(1e-30), max=1.0)
            # backtracking line search, every element at once
            accepted = ~active
            x_new, f_new, g_new = x.clone(), f.clone(), g.clone()
            for _bt in range(self.max_backtracks + 1):
                trial = ~accepted
                xt = x + t[:, None] * d
                xt[~trial] = x_new[~trial]
                self._set(xt)
                ft, gt = self._eval(closure)
                ok = trial & torch.isfinite(ft) & (ft <= f + self.c1 * t * gd)
                x_new[ok], f_new[ok], g_new[ok] = xt[ok], ft[ok], gt[ok]
                accepted = accepted | ok
                if bool(accepted.all()):
                    break
                t = torch.where(accepted, t, t * self.backtrack)
            failed = ~accepted  # no decrease found: keep the point, restart the history
            if bool(failed.any()):
                valid[failed] = False
                has_curv[failed] = False
                gamma[failed] = 1.0
            moved = active & accepted
            s = x_new - x
            y = g_new - g
            sy = (s * y).sum(1)
            store = moved & (sy > 1e-10)
            if bool(store.any()):
                S[store, slot] = s[store]
                Y[store, slot] = y[store]
                rho[store, slot] = 1.0 / sy[store]
                valid[store, slot] = True
                gamma[store] = sy[store] / (y[store] ** 2).sum(1)
                has_curv[store] = True
                # an element that did not store keeps its older pairs; this slot is not valid for it
                valid[~store, slot] = False
                slot = (slot + 1) % m
            df = (f - f_new).abs()
            step_size = (t[:, None] * d).abs().amax(1)
            x, f, g = x_new, f_new, g_new
            self.iterations += moved.long()
            active = (active & ~failed & (g.abs().amax(1) > self.tol_grad) & (df > self.tol_change)
                      & (step_size > self.tol_change))
        self._set(x)
        return f
