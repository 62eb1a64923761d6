"""Parameter files for the notebooks: loading, profiles, validation against the notebook.

A parameter file ``params/NAME.yaml`` is a flat mapping of notebook parameter name to value
(values may be nested mappings or lists). An optional top-level ``profiles`` mapping holds named
variants whose entries override the base keys::

    n_frames: 200
    optimizer: {lr: 0.01, steps: 500}
    profiles:
      quick: {n_frames: 10, optimizer: {steps: 20}}   # deep-merged: lr stays 0.01
      full: {}

Every key must be a parameter of the notebook's ``parameters`` cell (:func:`check_params`);
a typo is an error, never silently ignored. Every value must match the parameter's annotation
in that cell (``int``, ``float``, ``bool``, ``str``, ``list``, ``dict``; :func:`check_param_types`),
checked before a kernel starts, and lie in the range a number parameter declares at the end of
its comment: ``[lo, hi]`` (both ends included), ``[lo, ...]``, ``[..., hi]``, ``[> lo]`` or
``[< hi]``, e.g. ``turntable_views: int = 12  # frames of the turntable animation [1, ...]``.

The YAML loader used here reads ``1e-3`` as a float (plain PyYAML reads it as the string
``"1e-3"`` because YAML 1.1 demands a dot in the mantissa).
"""
from __future__ import annotations

import ast
import operator
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from dexavatar.config import RUN_PROFILES, YamlLoader, expand_dotted, merge_params, parse_value

__all__ = [
    "KNOWN_PROFILES",
    "NotebookParameter",
    "load_params",
    "parse_value",
    "merge_params",
    "expand_dotted",
    "notebook_parameters",
    "check_params",
    "check_param_types",
    "declared_range",
]

#: Profiles the kit's parameter files use; ``profile=`` may name any profile a file defines.
KNOWN_PROFILES = RUN_PROFILES

PROFILES_KEY = "profiles"


def load_params(path: str | Path, profile: str | None = None) -> dict:
    """Read a YAML parameter file into a dict, applying ``profiles[profile]`` over the base keys.

    Raises FileNotFoundError if the file is missing and ValueError if it is not valid YAML, its top
    level is not a mapping, its ``profiles`` entry is malformed, or ``profile`` is not one of the
    profiles it defines. A file without a ``profiles`` section accepts the kit's standard profile
    names (:data:`KNOWN_PROFILES`) and returns its base keys for them.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"parameter file {path} not found (expected a YAML mapping of parameter: value)")
    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=YamlLoader)
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"parameter file {path} could not be read: {exc}") from None
    except yaml.YAMLError as exc:
        detail = " ".join(str(exc).split())
        raise ValueError(f"parameter file {path} is not valid YAML: {detail}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(
            f"parameter file {path} must hold a mapping of parameter: value at the top level, "
            f"found {type(data).__name__}"
        )
    bad = [k for k in data if not isinstance(k, str)]
    if bad:
        raise ValueError(f"parameter file {path}: parameter names must be strings, found {bad!r}")

    profiles = data.pop(PROFILES_KEY, None)
    if profiles is None:
        if profile is not None and profile not in KNOWN_PROFILES:
            raise ValueError(
                f"parameter file {path} defines no profiles; unknown profile {profile!r} "
                f"(standard profiles: {', '.join(KNOWN_PROFILES)})"
            )
        return data
    if not isinstance(profiles, dict) or not all(isinstance(v, dict) or v is None for v in profiles.values()):
        raise ValueError(
            f"parameter file {path}: '{PROFILES_KEY}' must map profile names to mappings of parameter: value"
        )
    if profile is None:
        return data
    if profile not in profiles:
        available = ", ".join(map(str, profiles)) or "(none)"
        raise ValueError(f"parameter file {path} has no profile {profile!r}; available profiles: {available}")
    return merge_params(data, profiles[profile] or {})


class NotebookParameter(NamedTuple):
    """One parameter of a notebook's ``parameters`` cell."""

    type: str  # the annotation as written ("str", "int", "dict", "None" when unannotated ...)
    default: Any  # the default evaluated as a Python literal (the source text if not a literal)
    help: str  # the trailing comment


def _inspect(notebook_path: Path) -> dict:
    import nbformat
    import papermill

    try:
        return papermill.inspect_notebook(str(notebook_path))
    except ValueError as exc:  # no kernel name / language in the notebook's metadata
        if "kernel" not in str(exc).lower() and "language" not in str(exc).lower():
            raise
    nb = nbformat.read(str(notebook_path), as_version=4)
    nb.metadata.setdefault("kernelspec", {"name": "python3", "display_name": "Python 3", "language": "python"})
    nb.metadata.setdefault("language_info", {"name": "python"})
    with tempfile.TemporaryDirectory() as tmp:
        copy_path = Path(tmp) / notebook_path.name
        nbformat.write(nb, str(copy_path))
        return papermill.inspect_notebook(str(copy_path))


def notebook_parameters(notebook_path: str | Path) -> dict[str, NotebookParameter]:
    """The notebook's parameters: ``name -> NotebookParameter(type, default, help)`` in cell order."""
    notebook_path = Path(notebook_path)
    if not notebook_path.is_file():
        raise FileNotFoundError(f"notebook {notebook_path} not found")
    out = {}
    for name, info in _inspect(notebook_path).items():
        source = info.get("default")
        try:
            default = ast.literal_eval(source) if isinstance(source, str) else source
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            default = source
        out[name] = NotebookParameter(str(info.get("inferred_type_name", "None")), default, info.get("help") or "")
    return out


def check_params(
    params: Mapping[str, Any],
    notebook_path: str | Path,
    source: str | None = None,
    notebook_params: Mapping[str, NotebookParameter] | None = None,
) -> None:
    """Raise ValueError naming every key of ``params`` that the notebook has no parameter for.

    ``source`` (e.g. the parameter file) is named in the message; ``notebook_params`` may pass an
    already computed :func:`notebook_parameters` result.
    """
    valid = notebook_params if notebook_params is not None else notebook_parameters(notebook_path)
    unknown = [k for k in params if k not in valid]
    if unknown:
        where = f" (from {source})" if source else ""
        names = ", ".join(repr(k) for k in unknown)
        plural = "s" if len(unknown) > 1 else ""
        raise ValueError(
            f"unknown parameter{plural} {names}{where} for notebook {Path(notebook_path).name}; "
            f"valid parameters: {', '.join(valid) or '(none: the notebook has no parameters cell)'}"
        )


#: annotation -> (accepted Python types, words for the message)
_TYPES = {
    "int": ((int,), "an integer"),
    "float": ((int, float), "a number"),
    "bool": ((bool,), "true or false"),
    "str": ((str,), "a string"),
    "list": ((list, tuple), "a list such as [1, 2]"),
    "dict": ((dict,), "a mapping such as {a: 1}"),
}


def check_param_types(
    params: Mapping[str, Any],
    notebook_params: Mapping[str, NotebookParameter],
    source: str | None = None,
    notebook_name: str = "the notebook",
) -> None:
    """Raise ValueError naming the first value of ``params`` that does not match its parameter's
    annotation (:data:`_TYPES`; ``bool`` is not accepted as a number, ``None`` only where the
    default is ``None``; unannotated parameters are not checked), or lies outside the range a
    number parameter declares in its comment (module doc). ``source`` is named in the message."""
    for key, value in params.items():
        spec = notebook_params.get(key)
        if spec is None or spec.type not in _TYPES:
            continue
        if value is None and spec.default is None:
            continue
        accepted, words = _TYPES[spec.type]
        ok = isinstance(value, accepted) and not (spec.type in ("int", "float") and isinstance(value, bool))
        if not ok:
            where = f" (from {source})" if source else ""
            raise ValueError(
                f"parameter {key!r}{where} must be {words} ({notebook_name} declares {key}: {spec.type}), "
                f"got {value!r} ({type(value).__name__}); e.g. --set {key}={_example(spec)}")
        if spec.type in ("int", "float"):
            bounds = declared_range(spec.help)
            bad = [text for op, limit, text in bounds if not op(value, limit)]
            if bad:
                where = f" (from {source})" if source else ""
                raise ValueError(
                    f"parameter {key!r}{where} must be {' and '.join(bad)} ({notebook_name} declares "
                    f"{key}: {spec.type} {', '.join(t for _, _, t in bounds)}), got {value!r}; e.g. --set "
                    f"{key}={_example(spec)}")


_NUMBER = r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?"
_STRICT = re.compile(rf"\[\s*(>|<)\s*({_NUMBER})\s*\]\s*$")
_INTERVAL = re.compile(rf"\[\s*({_NUMBER}|\.\.\.)\s*,\s*({_NUMBER}|\.\.\.)\s*\]\s*$")


def declared_range(help_text: str) -> list[tuple]:
    """The range a parameter's comment declares at its end (module doc), as
    ``[(comparison, limit, text)]`` (empty when it declares none): ``"... [1, ...]"`` ->
    ``[(operator.ge, 1.0, ">= 1")]``; ``"... [0, 1]"`` -> two bounds; ``"... [> 0]"`` -> one
    strict bound. (A parameter line may hold one ``=`` only, papermill's rule: hence no ``>=``.)"""
    text = (help_text or "").strip()
    m = _STRICT.search(text)
    if m:
        op = operator.gt if m.group(1) == ">" else operator.lt
        return [(op, float(m.group(2)), f"{m.group(1)} {m.group(2)}")]
    m = _INTERVAL.search(text)
    if not m or m.group(1) == m.group(2) == "...":
        return []
    out = []
    if m.group(1) != "...":
        out.append((operator.ge, float(m.group(1)), f">= {m.group(1)}"))
    if m.group(2) != "...":
        out.append((operator.le, float(m.group(2)), f"<= {m.group(2)}"))
    return out


def _example(spec: NotebookParameter) -> str:
    if spec.type in ("list", "dict") or isinstance(spec.default, (list, dict)):
        return yaml.safe_dump(spec.default, default_flow_style=True).strip() if spec.default is not None else "..."
    if isinstance(spec.default, bool):
        return str(spec.default).lower()
    return str(spec.default) if spec.default is not None else "..."
