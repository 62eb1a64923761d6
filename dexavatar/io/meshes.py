"""Export fitted mesh sequences: OBJ per frame, or one animated glTF binary (.glb).

- :func:`export_obj_sequence` writes ``frame_000000.obj``, ``frame_000001.obj``, ... (vertices
  in metres, 1-based triangle faces, no normals; ~0.9 MB per frame for the open model's 13,718
  vertices), which Blender, MeshLab and trimesh open.
- :func:`export_gltf` writes a single ``.glb``: frame 0 is the mesh; frames 1..T-1 are
  morph targets (float32 displacements from frame 0) and one animation drives their weights,
  one target at full weight per keyframe (linear interpolation between consecutive frames
  equals linear interpolation of the vertices). Size ≈ 12 · V · T bytes plus the faces
  (~16 MB for 100 frames of the open model). Opened by Blender's glTF importer, three.js /
  <model-viewer>, and trimesh (which reads the first frame's mesh). No normals are written:
  viewers compute them.

Coordinates are the kit's (SMPL-X: y up, the body facing +z), which is glTF's convention too
(y up, +z forward of the asset).
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["export_obj_sequence", "export_gltf", "read_glb_json"]

_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942
_FLOAT, _UINT32 = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def _as_numpy(array, name):
    if hasattr(array, "detach"):
        array = array.detach().cpu().numpy()
    return np.asarray(array)


def _check(vertices, faces):
    v = _as_numpy(vertices, "vertices").astype(np.float32)
    if v.ndim == 2:
        v = v[None]
    if v.ndim != 3 or v.shape[-1] != 3 or len(v) == 0:
        raise ValueError(f"vertices: expected (T, V, 3) with T >= 1, got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("vertices: contain NaN or inf")
    f = _as_numpy(faces, "faces")
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces: expected an integer (F, 3) array, got {f.dtype} {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= v.shape[1]):
        raise ValueError(f"faces: indices must be in [0, {v.shape[1]}), got [{f.min()}, {f.max()}]")
    return v, f.astype(np.int64)


def export_obj_sequence(vertices, faces, folder, prefix: str = "frame_", progress: bool = False) -> list[Path]:
    """Write one Wavefront OBJ per frame; returns the paths in frame order.

    Parameters
    ----------
    vertices : (T, V, 3) array (or (V, 3) for one frame), metres
    faces : (F, 3) int array
    folder : str or Path
        Created if needed; existing files of the same names are overwritten.
    prefix : str
        File names are ``{prefix}{t:06d}.obj``.
    progress : bool
        tqdm progress bar.
    """
    v, f = _check(vertices, faces)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    face_block = "\n".join(f"f {a} {b} {c}" for a, b, c in (f + 1).tolist()) + "\n"
    iterator = range(len(v))
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc="OBJ", unit="frame", leave=False)
    paths = []
    for t in iterator:
        path = folder / f"{prefix}{t:06d}.obj"
        vert_block = "\n".join(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v[t].tolist())
        path.write_text(f"# DexAvatar frame {t}\n{vert_block}\n{face_block}", encoding="ascii")
        paths.append(path)
    return paths


def export_gltf(vertices, faces, path, fps: float = 25.0, name: str = "dexavatar") -> Path:
    """Write the sequence as one ``.glb`` with morph-target animation (see the module doc).

    Parameters
    ----------
    vertices : (T, V, 3) array (or (V, 3)), metres
    faces : (F, 3) int array
    path : str or Path
        Output file (``.glb``).
    fps : float
        Frame rate of the animation (keyframe ``t`` at ``t / fps`` seconds).
    name : str
        Mesh / node name.
    """
    v, f = _check(vertices, faces)
    if not fps > 0:
        raise ValueError(f"fps: expected a positive frame rate, got {fps}")
    T, V = v.shape[:2]
    chunks: list[bytes] = []
    views, accessors = [], []
    offset = 0

    def add(data: np.ndarray, target=None, **accessor):
        nonlocal offset
        raw = np.ascontiguousarray(data).tobytes()
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        views.append(view)
        pad = (-len(raw)) % 4
        chunks.append(raw + b"\0" * pad)
        offset += len(raw) + pad
        accessors.append({"bufferView": len(views) - 1, **accessor})
        return len(accessors) - 1

    def vec3(data):
        return add(
            data.astype(np.float32),
            _ARRAY_BUFFER,
            componentType=_FLOAT,
            count=int(len(data)),
            type="VEC3",
            min=data.min(0).astype(float).tolist(),
            max=data.max(0).astype(float).tolist(),
        )

    position = vec3(v[0])
    indices = add(
        f.astype(np.uint32).reshape(-1),
        _ELEMENT_ARRAY_BUFFER,
        componentType=_UINT32,
        count=int(f.size),
        type="SCALAR",
        min=[int(f.min())] if f.size else [0],
        max=[int(f.max())] if f.size else [0],
    )
    primitive = {"attributes": {"POSITION": position}, "indices": indices, "mode": 4}
    mesh: dict[str, Any] = {"name": name, "primitives": [primitive]}
    gltf: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": "dexavatar.io.meshes"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": name, "mesh": 0}],
        "meshes": [mesh],
        "extras": {"frames": int(T), "fps": float(fps), "vertices": int(V)},
    }
    if T > 1:
        targets = [{"POSITION": vec3(v[t] - v[0])} for t in range(1, T)]
        primitive["targets"] = targets
        mesh["weights"] = [0.0] * (T - 1)
        mesh["extras"] = {"targetNames": [f"frame_{t:06d}" for t in range(1, T)]}
        times = np.arange(T, dtype=np.float32) / np.float32(fps)
        weights = np.zeros((T, T - 1), np.float32)
        weights[np.arange(1, T), np.arange(T - 1)] = 1.0  # frame 0: all zero
        time_acc = add(
            times, None, componentType=_FLOAT, count=T, type="SCALAR", min=[float(times[0])], max=[float(times[-1])]
        )
        weight_acc = add(weights.reshape(-1), None, componentType=_FLOAT, count=int(weights.size), type="SCALAR")
        gltf["animations"] = [
            {
                "name": "fit",
                "samplers": [{"input": time_acc, "output": weight_acc, "interpolation": "LINEAR"}],
                "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}],
            }
        ]
    gltf["buffers"] = [{"byteLength": offset}]
    gltf["bufferViews"] = views
    gltf["accessors"] = accessors
    js = json.dumps(gltf, separators=(",", ":")).encode("utf-8")
    js += b" " * ((-len(js)) % 4)
    binary = b"".join(chunks)
    total = 12 + 8 + len(js) + 8 + len(binary)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        fh.write(struct.pack("<III", _GLB_MAGIC, 2, total))
        fh.write(struct.pack("<II", len(js), _JSON_CHUNK) + js)
        fh.write(struct.pack("<II", len(binary), _BIN_CHUNK) + binary)
    return path


def read_glb_json(path) -> tuple[dict, bytes]:
    """(glTF JSON dict, binary chunk) of a ``.glb`` file; ValueError if it is not a valid GLB 2."""
    data = Path(path).read_bytes()
    if len(data) < 20:
        raise ValueError(f"{path}: too short for a GLB file")
    magic, version, total = struct.unpack_from("<III", data, 0)
    if magic != _GLB_MAGIC or version != 2 or total != len(data):
        raise ValueError(
            f"{path}: not a GLB 2 file (magic {magic:#x}, version {version}, length {total} vs {len(data)})"
        )
    n, kind = struct.unpack_from("<II", data, 12)
    if kind != _JSON_CHUNK:
        raise ValueError(f"{path}: first chunk is not JSON")
    gltf = json.loads(data[20 : 20 + n].decode("utf-8"))
    rest = 20 + n
    binary = b""
    if rest < len(data):
        m, kind = struct.unpack_from("<II", data, rest)
        if kind != _BIN_CHUNK:
            raise ValueError(f"{path}: second chunk is not BIN")
        binary = data[rest + 8 : rest + 8 + m]
    return gltf, binary
