"""Benchmark: prior training throughput and quick-run wall time (SignBPoser, SignHPoser, VPoser-like).

Run: ``python tests/benchmarks/bm_priors.py`` (prints figures; asserts nothing).

1. Training samples per second at batch 256 with the full six-term loss (mesh term through the
   body model on the 600-vertex subset, biomech term on for the sign priors), paper width 512.
2. Wall time of one quick training run of each (``TrainConfig.quick()`` on the quick embedded
   corpus, ``profile_entry("quick", "prior_data")``), and of its DEV/TEST evaluation. The corpora are
   generated into the cache on first use (not timed).
"""
from __future__ import annotations

import os
import platform
import time

import torch


def steps_per_second(cfg, body_model, batch: int, steps: int = 5, warmup: int = 2, repeat: int = 3) -> list[float]:
    """Steps per second of ``repeat`` timed blocks of ``steps`` Adam steps (the machine is shared:
    report the best block and the median)."""
    from dexavatar.priors import build_prior, canonical_rotvec, loss_context, prior_loss, skin

    torch.manual_seed(0)
    model = build_prior(cfg)
    ctx = loss_context(cfg, body_model)
    x = canonical_rotvec(torch.randn(batch, cfg.num_joints, 3) * 0.3)
    with torch.no_grad():
        targets = skin(body_model, x, ctx)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)

    def step():
        total, _ = prior_loss(model, x, cfg, body_model, ctx, target_vertices=targets)
        opt.zero_grad()
        total.backward()
        opt.step()

    for _ in range(warmup):
        step()
    rates = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        rates.append(steps / (time.perf_counter() - t0))
    return rates


def main() -> None:
    from dexavatar.body_model import load_body_model
    from dexavatar.config import profile_entry
    from dexavatar.priors import (
        PriorConfig,
        TrainConfig,
        eval_targets,
        evaluate_prior,
        prior_dataset,
        train_prior,
    )

    model = load_body_model()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"threads {torch.get_num_threads()}")
    print(f"model: {model.kind}, {model.num_vertices} vertices")
    priors = {
        "SignBPoser (f+bio, z33)": PriorConfig("body", "f+bio"),
        "SignHPoser (f+bio, z23)": PriorConfig("hand", "f+bio"),
        "VPoser-like (u, z32)": PriorConfig("generic", "u"),
    }
    print("\n1. training throughput, batch 256, six-term loss (mesh on 600 vertices)")
    for name, cfg in priors.items():
        rates = sorted(steps_per_second(cfg, model, 256))
        best, median = rates[-1], rates[len(rates) // 2]
        print(f"   {name:26s} {best * 256:8.0f} samples/s best, {median * 256:8.0f} median  "
              f"({1000 / best:6.1f} ms/step best)")

    print("\n2. one quick run each (TrainConfig.quick(), quick corpus)")
    tc = TrainConfig.quick()
    print(f"   {tc}")
    for name, cfg in priors.items():
        t0 = time.perf_counter()
        data = prior_dataset(cfg.kind, cfg.variant, model, profile="quick", progress=False, **profile_entry("quick", "prior_data"))
        t_data = time.perf_counter() - t0
        result = train_prior(cfg, tc, data, model, progress=False)
        t0 = time.perf_counter()
        targets = eval_targets(data, cfg.kind, model)
        t_targets = time.perf_counter() - t0
        t0 = time.perf_counter()
        ev = evaluate_prior(result.model, data, cfg.kind, model, targets=targets)
        t_eval = time.perf_counter() - t0
        print(f"   {name:26s} train {result.seconds:5.1f} s ({result.train_frames} poses, "
              f"{len(result.history)} epochs, {result.samples_per_s:5.0f} samples/s); data {t_data:4.1f} s; "
              f"eval targets {t_targets:4.1f} s + eval {t_eval:4.1f} s; DEV MPJPE {ev['dev_mpjpe_mm']:.1f} mm, "
              f"MPVPE {ev['dev_mpvpe_mm']:.1f} mm; sample violation rate {ev['sample_violation_rate']:.3f}")


if __name__ == "__main__":
    main()
