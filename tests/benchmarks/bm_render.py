"""Off-screen render timings (prints figures, asserts nothing).

Run as ``python tests/benchmarks/bm_render.py``. For a 10,242-vertex mesh (an icosphere with 5
subdivisions, about the size of an SMPL-X body's 10,475 vertices) it prints:

- the cold start: importing pyrender and opening the first context;
- the one-off cost of creating a renderer (OpenGL context) per image size and of the first
  render into it (shader compilation);
- the mean and spread of the time per frame over 20 frames after a warm-up, for
  ``render_mesh`` (RGBA), ``render_mesh(supersample=2)`` and ``render_depth``, at 514 x 300
  and 512 x 512.
"""
from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from dexavatar import render  # noqa: E402
from dexavatar.camera import front_camera  # noqa: E402

SIZES = ((514, 300), (512, 512))
N_FRAMES = 20


def _mesh() -> tuple[np.ndarray, np.ndarray]:
    """A 10,242-vertex icosphere of radius 0.35 m at the default camera target."""
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.35)
    return np.asarray(sphere.vertices) + [0.0, 0.1, 0.0], np.asarray(sphere.faces)


def _time_ms(function, n: int = N_FRAMES) -> tuple[float, float]:
    """Mean and standard deviation of ``function()``'s wall time in ms over ``n`` calls."""
    times = []
    for _ in range(n):
        start = time.perf_counter()
        function()
        times.append((time.perf_counter() - start) * 1e3)
    return float(np.mean(times)), float(np.std(times))


def main() -> None:
    start = time.perf_counter()
    try:
        render.backend._pyrender()
    except render.RenderUnavailable as error:
        print(error)
        return
    imported = (time.perf_counter() - start) * 1e3
    start = time.perf_counter()
    if not render.rendering_available():
        print("rendering unavailable: install libosmesa6 and pyrender2==0.2.2 (see dexavatar.render)")
        return
    probed = (time.perf_counter() - start) * 1e3
    print(f"cold start: import pyrender {imported:.0f} ms; first context + tiny render "
          f"(rendering_available) {probed:.0f} ms")
    render.free_renderers()
    vertices, faces = _mesh()
    print(f"mesh: {len(vertices)} vertices, {len(faces)} faces; PYOPENGL_PLATFORM="
          f"{os.environ.get('PYOPENGL_PLATFORM')}; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs")
    for width, height in SIZES:
        camera = front_camera(width=width, height=height)
        start = time.perf_counter()
        render.backend._renderer(width, height)
        created = (time.perf_counter() - start) * 1e3
        start = time.perf_counter()
        render.render_mesh(vertices, faces, camera)
        first = (time.perf_counter() - start) * 1e3
        print(f"\n{width}x{height}: renderer creation {created:.1f} ms, first render {first:.1f} ms")
        cases = {
            "render_mesh": lambda: render.render_mesh(vertices, faces, camera),
            "render_mesh supersample=2": lambda: render.render_mesh(vertices, faces, camera, supersample=2),
            "render_depth": lambda: render.render_depth(vertices, faces, camera),
        }
        for name, function in cases.items():
            function()  # warm-up (e.g. the 2x renderer's context and shaders)
            mean, std = _time_ms(function)
            print(f"  {name:<28s} {mean:7.1f} ms/frame (sd {std:.1f}, {N_FRAMES} frames)")
    render.free_renderers()


if __name__ == "__main__":
    main()
