"""Method presets (``params/methods/*.yaml``): a fitting method is data, not code.

A preset names the priors, the free variables, the options and the stage schedule. Weights are
lists with one value per stage (a scalar applies to every stage); the number of stages is the
longest list. A preset may start from another (``base: dexavatar``) and override keys; nested
mappings merge key by key. Unknown keys are errors.

Keys (defaults in :data:`DEFAULTS`):

==================  =============================================================================
``label``           the name tables print
``kind``            ``fit`` or ``init_only`` (the regressors' output, no optimisation)
``body_prior``      checkpoint name of the body prior (``results/checkpoints/NAME.pt``), or
                    ``""``: the body pose is optimised directly as axis-angle
``hand_prior``      checkpoint name of the hand prior, or ``""`` (direct axis-angle)
``free``            what is optimised: ``body``, ``hands`` (latents, or poses without a prior),
                    and optionally ``global_orient``, ``transl``, ``betas``
``temporal``        frame after frame with the temporal term (else all frames independently)
``schedule``        how a ``temporal`` preset walks a clip: ``frame`` (default, the released
                    protocol: frame after frame, each frame's body pose pulled to the previous
                    frame's *fixed* fit) or ``sequence`` (windows of ``window`` frames fitted as one
                    joint problem: the temporal term couples neighbouring frames *inside* the batch,
                    differentiable both ways; a window's first frame is pulled to the previous
                    window's last fit, the clip's first frame to the regressor's pose). A sign's
                    window is one L-BFGS problem (its frames are coupled)
``window``          frames per window of ``schedule: sequence`` (default 16; 0 = the whole clip);
                    windows are chained, not overlapping; ``batch_size`` caps the frames of one
                    batch (windows of several signs are packed together up to it, at least one
                    window)
``warm_start``      sequential fits start each frame from the previous frame's solution (``frame``
                    schedule only; ``sequence`` starts every frame as ``latent_init`` says)
``latent_init``     ``zero`` (released code) or ``encode`` (the regressor pose's posterior mean)
``one_handed``      ``decision`` (Hand Decision Maker), ``truth`` (oracle, for ablations), ``off``
``decision``        ``released`` (the released code's wrist-motion ratio rule on the fitted frames,
                    ambiguous -> left) or ``track`` (the kit's rule on the sign's whole detected
                    track: motion, then the higher, then the more confident wrist;
                    :func:`~dexavatar.fitting.hand_decision.track_rule`)
``hand_free``       ``both`` (both hands' variables optimised) or ``dominant`` (released code: in a
                    one-handed sign only the dominant hand's latent / pose is free, the other
                    stays at its start)
``hand_init_sigma`` robust scale (rad) of the hands' init-supervision term: 0 (kit default) = L1 on
                    every pose coordinate, like the body's; > 0 = Geman-McClure with that σ on every
                    coordinate (the released code robustifies the hand init term)
``hand_target``     init-supervision target of the hands: ``hamer`` (hand regressor) or
                    ``regressor`` (the body regressor's hands)
``sigma_px``        Geman-McClure scale of the keypoint term (pixels, paper: 100)
``biomech_mode``    ``linear_mean`` (released code) or ``squared`` (paper eq. 8)
``penetration``     ``refresh`` (re-detect colliding pairs every N evaluations), ``max_pairs``,
                    ``unit_m`` (intrusion depths are measured in this unit, default 0.01 = cm)
``camera_init``     SMPLify-X's camera / orientation initialisation before the pose stages:
                    ``enabled`` (default false), ``points`` (COCO torso points, default
                    shoulders 5, 6 and hips 11, 12; each used where its confidence exceeds
                    ``min_conf``), ``iterations`` (LBFGS), ``depth_weight`` (w (Δz)², metres:
                    SMPLify-X's depth term). Depth by similar triangles, then global orientation
                    and translation fitted to those points; they stay free afterwards only if
                    ``free`` names them
``lbfgs``           ``optimizer``: ``batched`` (default: every problem of the batch, a frame of a
                    sign or a sign's window, its own L-BFGS with its own history and strong-Wolfe
                    line search, :class:`~dexavatar.fitting.lbfgs.BatchedLBFGS`: a sign's fit does
                    not depend on the other signs of its batch) or ``torch`` (one
                    ``torch.optim.LBFGS``, strong Wolfe, over the batch's summed loss: the signs
                    share curvature pairs and step lengths, so a fit depends on its batch mates;
                    docs/decisions.md); ``lr`` (first trial step),
                    ``iterations`` (LBFGS iterations of one ``optimizer.step``),
                    ``steps`` (``optimizer.step`` calls per stage, default 1; the released code, like
                    SMPLify-X's, calls step up to 30 times with 30 inner iterations each and stops
                    early when the loss changes by less than ``tolerance_change`` relative between
                    steps), ``tolerance_grad``, ``tolerance_change``, ``history_size``
``batch_size``      elements (signs x frames) optimised together
``weights``         per-stage lists: ``data`` (x 1000 / H, squared), ``init_body_core``,
                    ``init_body_rest``, ``init_lhand``, ``init_rhand`` (L1 on the pose),
                    ``body_prior``, ``hand_prior`` (w, applied as w² ‖z‖²; direct poses: w² ‖θ − mean‖²),
                    ``body_joints``, ``hand_joints``, ``face_joints`` (per-joint γ, squared with
                    the confidence, released code), ``collision``, ``shape`` (w² ‖β‖²),
                    ``temporal`` (body only), ``body_biomech``, ``hand_biomech``
==================  =============================================================================

Loss scale follows the released code (docs/conventions.md, "Fitting"): ``data² Σ_i (γ_i ω_i)² ρ(r_i)`` summed over
joints and coordinates, ρ = Geman-McClure(σ = ``sigma_px``), the body regressor's 11 core joints
(body_pose 0-10: hips, spine, knees, ankles, feet) supervised apart from the rest.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from dexavatar import paths
from dexavatar.config import YamlLoader, merge_params

__all__ = ["Method", "load_method", "list_methods", "methods_dir", "WEIGHT_KEYS", "DEFAULTS"]

WEIGHT_KEYS = ("data", "init_body_core", "init_body_rest", "init_lhand", "init_rhand", "body_prior",
               "hand_prior", "body_joints", "hand_joints", "face_joints", "collision", "shape", "temporal",
               "body_biomech", "hand_biomech")
FREE_KEYS = ("body", "hands", "global_orient", "transl", "betas")
#: option keys :meth:`Method.to_dict` omits while they hold these defaults (cache keys unchanged)
_QUIET_DEFAULTS = {"schedule": "frame", "window": 16}

DEFAULTS = {
    "label": "",
    "description": "",
    "kind": "fit",
    "body_prior": "",
    "hand_prior": "",
    "free": ["body", "hands"],
    "temporal": False,
    "schedule": "frame",
    "window": 16,
    "warm_start": True,
    "latent_init": "zero",
    "one_handed": "off",
    "decision": "released",
    "hand_free": "both",
    "hand_init_sigma": 0.0,
    "hand_target": "regressor",
    "sigma_px": 100.0,
    "biomech_mode": "linear_mean",
    "penetration": {"refresh": 10, "max_pairs": 4000, "unit_m": 0.01},
    "camera_init": {"enabled": False, "points": [5, 6, 11, 12], "min_conf": 0.3, "iterations": 30,
                    "depth_weight": 100.0},
    "lbfgs": {"optimizer": "batched", "lr": 0.5, "iterations": 30, "steps": 1, "tolerance_grad": 1e-9, "tolerance_change": 1e-9, "history_size": 100},
    "batch_size": 64,
    "weights": {k: 0.0 for k in WEIGHT_KEYS},
}


def methods_dir() -> Path:
    return paths.params_dir() / "methods"


def list_methods() -> list[str]:
    """Names of the presets in ``params/methods``."""
    return sorted(p.stem for p in methods_dir().glob("*.yaml"))


@dataclass(frozen=True)
class Method:
    """A loaded preset (see the module doc). ``stages``: one weight dict per stage."""

    name: str
    options: dict
    stages: tuple = field(default_factory=tuple)
    source: str = ""

    def __getattr__(self, key):
        opts = object.__getattribute__(self, "options")
        if key in opts:
            return opts[key]
        raise AttributeError(key)

    @property
    def num_stages(self) -> int:
        return len(self.stages)

    def to_dict(self) -> dict:
        """The options with name and source. Keys added after the fit caches were keyed
        (:data:`_QUIET_DEFAULTS`) are left out while at their default, so a preset that does not
        use them keeps its cache key (and its cached fits)."""
        opts = {k: v for k, v in copy.deepcopy(self.options).items()
                if not (k in _QUIET_DEFAULTS and v == _QUIET_DEFAULTS[k])}
        return {"name": self.name, **opts, "source": self.source}


def _merge(base: dict, override: dict) -> dict:
    """``base`` updated by ``override``, nested mappings key by key (the parameter files' rule)."""
    return merge_params(base, override)


def _read(path: Path) -> dict:
    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=YamlLoader) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"method preset {path}: not valid YAML ({e})") from None
    if not isinstance(data, dict):
        raise ValueError(f"method preset {path}: expected a mapping of keys, got {type(data).__name__}")
    return data


def _resolve(name_or_path, seen: tuple = ()) -> tuple[dict, Path]:
    p = Path(str(name_or_path))
    path = p if (p.suffix in (".yaml", ".yml") or p.is_file()) else methods_dir() / f"{name_or_path}.yaml"
    if not path.exists():
        raise FileNotFoundError(f"no method preset {name_or_path!r} (looked for {path}); presets: "
                                f"{', '.join(list_methods())}")
    if path.resolve() in seen:
        raise ValueError(f"method preset {path}: 'base' chain loops ({' -> '.join(str(s) for s in seen)})")
    data = _read(path)
    base = data.pop("base", None)
    if base:
        parent, _ = _resolve(base, seen + (path.resolve(),))
        data = _merge(parent, data)
    return data, path


def load_method(name_or_path, **overrides) -> Method:
    """A preset by name (``params/methods/NAME.yaml``) or path; ``overrides`` merge on top
    (e.g. ``load_method("dexavatar", lbfgs={"iterations": 10})``)."""
    data, path = _resolve(name_or_path)
    data = _merge(data, overrides)
    unknown = sorted(set(data) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"method preset {path}: unknown keys {unknown}; known: {sorted(DEFAULTS)}")
    opts = _merge(DEFAULTS, data)
    w_unknown = sorted(set(opts["weights"]) - set(WEIGHT_KEYS))
    if w_unknown:
        raise ValueError(f"method preset {path}: unknown weights {w_unknown}; known: {list(WEIGHT_KEYS)}")
    for key, allowed in (("kind", ("fit", "init_only")), ("latent_init", ("zero", "encode")),
                         ("one_handed", ("decision", "truth", "off")), ("decision", ("released", "track")),
                         ("hand_free", ("both", "dominant")),
                         ("hand_target", ("hamer", "regressor")), ("biomech_mode", ("linear_mean", "squared"))):
        if opts[key] not in allowed:
            raise ValueError(f"method preset {path}: {key} must be one of {allowed}, got {opts[key]!r}")
    ci = opts["camera_init"]
    if not isinstance(ci, dict) or sorted(set(ci) - set(DEFAULTS["camera_init"])):
        raise ValueError(f"method preset {path}: camera_init must be a mapping with keys "
                         f"{sorted(DEFAULTS['camera_init'])}, got {ci!r}")
    pts = ci["points"]
    if (not isinstance(pts, (list, tuple)) or len(pts) < 2
            or not all(isinstance(i, int) and 0 <= i <= 22 for i in pts)):
        raise ValueError(f"method preset {path}: camera_init.points must list at least 2 COCO body points "
                         f"(0-22, e.g. [5, 6, 11, 12] shoulders and hips), got {pts!r}")
    if int(ci["iterations"]) < 1 or float(ci["depth_weight"]) < 0 or not 0 <= float(ci["min_conf"]) < 1:
        raise ValueError(f"method preset {path}: camera_init needs iterations >= 1, depth_weight >= 0 and "
                         f"0 <= min_conf < 1, got {ci!r}")
    if float(opts["hand_init_sigma"]) < 0:
        raise ValueError(f"method preset {path}: hand_init_sigma must be >= 0 (0: L1), got {opts['hand_init_sigma']!r}")
    lb = opts["lbfgs"]
    if (sorted(set(lb) - set(DEFAULTS["lbfgs"])) or int(lb["steps"]) < 1 or int(lb["iterations"]) < 1
            or lb["optimizer"] not in ("batched", "torch")):
        raise ValueError(f"method preset {path}: lbfgs takes {sorted(DEFAULTS['lbfgs'])} with steps >= 1, "
                         f"iterations >= 1 and optimizer 'batched' or 'torch', got {lb!r}")
    if opts["schedule"] not in ("frame", "sequence"):
        raise ValueError(f"method preset {path}: schedule must be 'frame' (frame after frame) or 'sequence' "
                         f"(windows fitted jointly), got {opts['schedule']!r}")
    if not isinstance(opts["window"], int) or isinstance(opts["window"], bool) or opts["window"] < 0:
        raise ValueError(f"method preset {path}: window must be a whole number of frames >= 1 (0: the whole clip), "
                         f"got {opts['window']!r}")
    if opts["schedule"] == "sequence":
        if not opts["temporal"]:
            raise ValueError(f"method preset {path}: schedule 'sequence' couples neighbouring frames by the "
                             "temporal term; set temporal: true (and a temporal weight), or use schedule: frame")
    bad_free = sorted(set(opts["free"]) - set(FREE_KEYS))
    if bad_free:
        raise ValueError(f"method preset {path}: free may hold {FREE_KEYS}, got {bad_free}")
    lengths = {k: len(v) for k, v in opts["weights"].items() if isinstance(v, (list, tuple))}
    n = max(lengths.values(), default=1)
    wrong = {k: m for k, m in lengths.items() if m not in (1, n)}
    if wrong:
        raise ValueError(f"method preset {path}: weight lists must have one value per stage ({n}); got {wrong}")
    stages = tuple({k: float(v[i] if isinstance(v, (list, tuple)) and len(v) == n else
                             (v[0] if isinstance(v, (list, tuple)) else v)) for k, v in opts["weights"].items()}
                   for i in range(n))
    name = Path(path).stem
    if not opts["label"]:
        opts["label"] = name
    return Method(name, opts, stages, str(path))
