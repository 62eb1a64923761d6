"""Benchmark: L_pen on the CPU (python-fcl detection + torch penalty) on the open body model.

Run: ``python tests/benchmarks/bm_collision.py`` (prints figures; asserts nothing).
Per frame: detection time, number of colliding pairs, loss + backward time (through the body
model's vertices only, and through the body model from the body pose).
"""
from __future__ import annotations

import os
import platform

import torch

from _timing import timeit


def main() -> None:
    from dexavatar.anatomy.poses import demo_pose
    from dexavatar.body_model import load_body_model
    from dexavatar.fitting import PenetrationTerm, penetration_loss

    model = load_body_model()
    term = PenetrationTerm(model)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"threads {torch.get_num_threads()}")
    print(f"model: {model.kind}, {model.num_vertices} vertices, {model.faces.shape[0]} faces, "
          f"{len(term.candidate_pairs)} part pairs tested")
    poses = {n: demo_pose(n, model) for n in ("t_pose", "arms_down", "signer_space", "fist")}
    poses["penetrating"] = demo_pose("hand_through_chest", model)
    for name, p in poses.items():
        with torch.no_grad():
            v = model(**p).vertices
        t_det = timeit(lambda: term.detect(v), repeat=10)
        pairs = term.detect(v)[0]

        def loss_bw():
            x = v.clone().requires_grad_(True)
            penetration_loss(x, model.faces, pairs).sum().backward()

        t_loss = timeit(loss_bw, repeat=10)

        def full():
            body = p["body_pose"].clone().requires_grad_(True)
            term(model(**{**p, "body_pose": body}).vertices).sum().backward()

        t_full = timeit(full, repeat=5)
        with torch.no_grad():
            loss = float(penetration_loss(v, model.faces, pairs)[0])
        print(f"{name:>13}: {len(pairs):5d} pairs, loss {loss:.3e} | detection {1e3 * t_det:6.1f} ms, "
              f"loss+backward (vertices) {1e3 * t_loss:6.2f} ms, model+detect+loss+backward (body pose) "
              f"{1e3 * t_full:6.1f} ms")


if __name__ == "__main__":
    main()
