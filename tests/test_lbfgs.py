"""BatchedLBFGS: B independent problems, each its own L-BFGS (dexavatar.fitting.lbfgs)."""
import torch

from dexavatar.fitting.lbfgs import BatchedLBFGS


def _problem(scales):
    """Rosenbrock-like valleys of different conditioning, one per element: (B,) losses."""
    s = torch.as_tensor(scales, dtype=torch.float64)

    def f(x):
        return (1 - x[:, 0]) ** 2 + s * (x[:, 1] - x[:, 0] ** 2) ** 2
    return f


def _solve(scales, iters=200):
    f = _problem(scales)
    x = torch.full((len(scales), 2), -1.0, dtype=torch.float64, requires_grad=True)
    opt = BatchedLBFGS([x], lr=1.0, max_iter=iters, tolerance_grad=1e-10, tolerance_change=1e-14)

    def closure():
        opt.zero_grad()
        loss = f(x)
        loss.sum().backward()
        return loss
    final = opt.step(closure)
    return x.detach(), final


def test_every_element_reaches_its_own_minimum():
    x, final = _solve([1.0, 10.0, 100.0])
    assert torch.allclose(x, torch.ones_like(x), atol=1e-4)
    assert (final < 1e-8).all()


def test_an_element_does_not_depend_on_its_batch():
    alone, _ = _solve([100.0])
    batched, _ = _solve([1.0, 100.0, 1000.0])
    # the summed-loss LBFGS would couple the step lengths; here the element's path is its own
    assert torch.allclose(alone[0], batched[1], atol=1e-12)


def test_a_non_finite_trial_is_backtracked_not_taken():
    x = torch.tensor([[3.0]], dtype=torch.float64, requires_grad=True)
    opt = BatchedLBFGS([x], lr=1.0, max_iter=50)

    def closure():
        opt.zero_grad()
        loss = torch.where(x[:, 0] < 4.0, (x[:, 0] - 1) ** 2, torch.full_like(x[:, 0], float("nan")))
        torch.nan_to_num(loss).sum().backward()
        return loss
    final = opt.step(closure)
    assert torch.isfinite(final).all() and abs(float(x) - 1.0) < 1e-4


def test_one_problem_takes_torchs_path():
    """On one problem the per-problem L-BFGS is torch's strong-Wolfe LBFGS: the same final loss and
    the same number of closure evaluations (Rosenbrock valleys, 30 iterations, step 0.5)."""
    for scale in (1.0, 10.0, 100.0):
        f = _problem([scale])
        x = torch.tensor([[-1.2, 1.0]], dtype=torch.float64, requires_grad=True)
        ref = torch.optim.LBFGS([x], lr=0.5, max_iter=30, line_search_fn="strong_wolfe", tolerance_grad=1e-9,
                                tolerance_change=1e-9)
        calls = [0]

        def summed():
            ref.zero_grad()
            loss = f(x).sum()
            loss.backward()
            calls[0] += 1
            return loss
        ref.step(summed)
        y = torch.tensor([[-1.2, 1.0]], dtype=torch.float64, requires_grad=True)
        opt = BatchedLBFGS([y], lr=0.5, max_iter=30, tolerance_grad=1e-9, tolerance_change=1e-9)

        def per_problem():
            opt.zero_grad()
            loss = f(y)
            loss.sum().backward()
            return loss
        final = opt.step(per_problem)
        assert opt.evaluations == calls[0]
        assert torch.allclose(final, f(x.detach()), rtol=1e-10, atol=1e-14)
