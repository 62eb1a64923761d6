"""Benchmark: the SMPL-X layer's forward and forward+backward time, and render time per frame.

Run: ``python tests/benchmarks/bm_body_model.py`` (prints figures; asserts nothing).
"""
from __future__ import annotations

import os
import platform

import torch

from _timing import timeit


def main() -> None:
    from dexavatar.anatomy.poses import demo_pose
    from dexavatar.body_model import load_body_model

    model = load_body_model()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"threads {torch.get_num_threads()}")
    print(f"model: {model.kind}, {model.num_vertices} vertices, posedirs {'yes' if model.posedirs is not None else 'none'}")
    for batch in (1, 64):
        g = torch.Generator().manual_seed(0)
        params = dict(body_pose=torch.randn(batch, 21, 3, generator=g) * 0.3,
                      left_hand_pose=torch.randn(batch, 15, 3, generator=g) * 0.3,
                      right_hand_pose=torch.randn(batch, 15, 3, generator=g) * 0.3,
                      betas=torch.randn(batch, 10, generator=g))
        with torch.no_grad():
            fwd = timeit(lambda: model(**params), repeat=20 if batch == 1 else 5)
        leaf = {k: v.clone().requires_grad_(True) for k, v in params.items()}
        both = timeit(lambda: model(**leaf).vertices.square().sum().backward(), repeat=20 if batch == 1 else 5)
        print(f"batch {batch:3d}: forward {1000 * fwd:8.2f} ms ({1000 * fwd / batch:6.2f} ms/sample), "
              f"forward+backward {1000 * both:8.2f} ms ({1000 * both / batch:6.2f} ms/sample)")

    from dexavatar import camera, render

    if not render.rendering_available():
        print("rendering: unavailable (apt-get install -y libosmesa6)")
        return
    v = model(**demo_pose("signer_space", model)).vertices[0].numpy()
    cam = camera.front_camera(514, 300)
    per = timeit(lambda: render.render_mesh(v, model.faces_np, cam), repeat=20)
    print(f"render 514x300, {model.num_vertices}-vertex body: {1000 * per:.1f} ms/frame")


if __name__ == "__main__":
    main()
