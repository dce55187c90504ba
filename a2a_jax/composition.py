"""Score composition: the six ways the paper turns one or two video diffusion models into one ε̂.

Notation: S = the small in-domain model, L = the large pretrained model (AnimateDiff/AnimateLCM);
``_c`` text-conditional, ``_u`` unconditional (S: text embedding × 0; L: the negative prompt
"bad quality, worse quality"); w = guidance scale (the paper's α), γ = prior strength.

The table as data: ``MODE_TABLE`` (name, the paper's label, which models, default w and γ).

=========================  ==============================================  ==============
mode                       ε̃                                               defaults
=========================  ==============================================  ==============
vanilla                    L_u + w (L_c − L_u)                             w 2.5
finetune                   L_u + w (L_c − L_u)   (L = finetuned weights)   w 7.5
dreambooth                 L_u + w (L_c − L_u)   (L = base + DreamBooth)   w 2.5
indomain                   S_u + w (S_c − S_u)                             w 2.5
pa   (paper eq. 2)         S_u + w (S_c + γ L_c − S_u)                     w 2.5, γ 0.1
ipa  (paper eq. 3)         L_u + w (L_c + γ S_c − L_u)                     w 2.5, γ 0.5
=========================  ==============================================  ==============

Defaults are the paper's (appendix, visual planning: 7.5 for directly finetuned AnimateDiff, 2.5
for every other technique; γ 0.1 for PA, 0.5 for IPA). The official code's form (``probadap_sampling``:
``adapted = S_c + γ L_c``, then ``S_u + w (adapted − S_u)``; inverted with S and L swapped) is the
same expression as eqs. 2 and 3, term for term.

Frame alignment (the planner's conditioning frame). The official planner samples 9 frames with
AnimateDiff + SparseCtrl: frame 0 is conditioned (through the ControlNet) on the current
observation, frames 1..8 are the plan; the in-domain model scores only frames 1..8 (with the
observation's latent as its own ``cond["frame"]``), and frame 0 takes AnimateDiff's plain CFG
ε (same w) in both PA and IPA. Here: the composed state has ``L.num_frames`` frames; when
``L.num_frames == S.num_frames + 1`` the small model sees ``x[:, 1:]`` and frame 0 gets
``L_u + w (L_c − L_u)``; when they are equal the frames align one to one. Any other pair of
frame counts is refused. Plans drop frame 0 (the regenerated observation) after sampling.

Arrays are channels-last latents ``(B, F, h, w, 4)``, ``t`` int32 ``(B,)``; ε̂ is float32.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
from jax.sharding import Mesh

from a2a_jax.config import setting
from a2a_jax.diffusion.sampling import EpsFn
from a2a_jax.diffusion.schedule import NoiseSchedule, assert_same_schedule
from a2a_jax.errors import UserError
from a2a_jax.parallel import local_devices, map_shards

EpsPair = tuple[jax.Array, jax.Array]
# pair_fn(x_t, t, cond) -> (eps_cond, eps_uncond): one batched model call gives both.
EpsPairFn = Callable[[jax.Array, jax.Array, Any], EpsPair]



@dataclasses.dataclass(frozen=True)
class Mode:
    """One adaptation mode: its table label (the paper's), the models it uses, and its planning
    defaults (paper appendix: w 7.5 for direct finetuning, 2.5 otherwise; γ 0.1 PA, 0.5 IPA)."""

    name: str
    label: str
    small: bool  # uses the in-domain model
    large: bool  # uses the pretrained model
    guidance: float
    prior_strength: float | None = None  # None: one model, no γ


MODE_TABLE = (
    Mode("vanilla", "Vanilla AnimateDiff", small=False, large=True, guidance=2.5),
    Mode("indomain", "In-Domain-Only", small=True, large=False, guidance=2.5),
    Mode("pa", "Prob. Adaptation", small=True, large=True, guidance=2.5, prior_strength=0.1),
    Mode("ipa", "Inverse Prob. Adaptation", small=True, large=True, guidance=2.5, prior_strength=0.5),
    Mode("finetune", "Direct Finetuning", small=False, large=True, guidance=7.5),
    Mode("dreambooth", "Subject Customization", small=False, large=True, guidance=2.5),
)
MODE_BY_NAME = {m.name: m for m in MODE_TABLE}
MODES = tuple(MODE_BY_NAME)


@dataclasses.dataclass(frozen=True, eq=False)
class ScoreModel:
    """A video diffusion model as the composer sees it.

    ``pair_fn(x_t (B, num_frames, h, w, 4), t (B,), cond) -> (eps_cond, eps_uncond)``, both shaped
    like ``x_t``. ``cond_fn(x_t, t, cond) -> eps_cond`` alone, from a call on B rows instead of 2B
    (None: ``pair_fn``'s first; see :meth:`conditional`). ``jittable`` is False when ``pair_fn``
    leaves JAX (torch behind DLPack).
    """

    name: str
    schedule: NoiseSchedule
    num_frames: int
    latent_hw: tuple[int, int]
    pair_fn: EpsPairFn
    jittable: bool
    cond_fn: EpsFn | None = None

    def conditional(self, x_t: jax.Array, t: jax.Array, cond: Any) -> jax.Array:
        """ε(x_t | text) alone."""
        return self.pair_fn(x_t, t, cond)[0] if self.cond_fn is None else self.cond_fn(x_t, t, cond)


@dataclasses.dataclass(frozen=True)
class CompositionConfig:
    """``mode`` in MODES; ``guidance`` (w) / ``prior_strength`` (γ) None -> the paper's defaults."""

    mode: str = setting("ipa", choices=MODES)  # adaptation mode
    guidance: float | None = None  # classifier-free guidance w; None: the mode's paper default
    prior_strength: float | None = None  # prior strength gamma of pa / ipa; None: the paper's default

    def __post_init__(self):
        if self.mode not in MODE_BY_NAME:
            raise ValueError(f"unknown composition mode {self.mode!r}; expected one of {MODES}")
        if self.prior_strength is not None and self.spec.prior_strength is None:
            composing = tuple(m.name for m in MODE_TABLE if m.prior_strength is not None)
            raise ValueError(f"prior_strength={self.prior_strength} given for mode {self.mode!r}; "
                             f"only {composing} compose two models")

    @property
    def spec(self) -> Mode:
        return MODE_BY_NAME[self.mode]

    @property
    def guidance_scale(self) -> float:
        return self.spec.guidance if self.guidance is None else float(self.guidance)

    @property
    def strength(self) -> float:
        """γ for pa/ipa; 0 for the single-model modes."""
        if self.spec.prior_strength is None:
            return 0.0
        return self.spec.prior_strength if self.prior_strength is None else float(self.prior_strength)

    @property
    def uses_small(self) -> bool:
        return self.spec.small

    @property
    def uses_large(self) -> bool:
        return self.spec.large


def eps_pairs(cfg: CompositionConfig, small: ScoreModel | None, large: ScoreModel | None, x_small: jax.Array,
              x_large: jax.Array, t: jax.Array, cond: dict) -> tuple[EpsPair | None, EpsPair | None]:
    """The ``(small_pair, large_pair)`` :func:`compose` reads for mode ``cfg.mode`` (None: a model
    the mode does not use), from ``x_small`` / ``x_large`` with ``cond["small"]`` / ``cond["large"]``.
    Where no term of the mode reads a model's ε_u its pair is ``(ε_c, None)``, from a call on B rows
    instead of 2B: IPA's S_u, and PA's L_u when the frames align one to one (no leading frame)."""
    both = small is not None and large is not None
    lead = large.num_frames - small.num_frames if both else 0

    def pair(m: ScoreModel | None, x: jax.Array, c: Any, uncond: bool) -> EpsPair | None:
        if m is None:
            return None
        return m.pair_fn(x, t, c) if uncond else (m.conditional(x, t, c), None)

    return (pair(small, x_small, cond.get("small"), not (both and cfg.mode == "ipa")),
            pair(large, x_large, cond.get("large"), not (both and cfg.mode == "pa" and lead == 0)))


def _guided(pair: EpsPair, w: float) -> jax.Array:
    cond, uncond = (e.astype(jnp.float32) for e in pair)
    return uncond + w * (cond - uncond)


def compose(cfg: CompositionConfig, small_pair: EpsPair | None, large_pair: EpsPair | None) -> jax.Array:
    """ε̃ from the models' ``(eps_cond, eps_uncond)`` pairs, per the table in the module docstring.

    pa/ipa: L's arrays may have one frame more than S's (conditioning frame first); that frame
    gets L's plain CFG ε. A pair's ε_u may be None where the mode reads none (:func:`eps_pairs`).
    Pure; float32 (B, F, h, w, C).
    """
    w, g = cfg.guidance_scale, cfg.strength
    if cfg.uses_small and small_pair is None:
        raise ValueError(f"composition mode {cfg.mode!r} needs the small (in-domain) model's ε pair, got None")
    if cfg.uses_large and large_pair is None:
        raise ValueError(f"composition mode {cfg.mode!r} needs the large (pretrained) model's ε pair, got None")
    if not cfg.uses_small:
        return _guided(large_pair, w)
    if not cfg.uses_large:
        return _guided(small_pair, w)
    (s_c, s_u), (l_c, l_u) = ((None if e is None else e.astype(jnp.float32) for e in p) for p in (small_pair, large_pair))
    lead = l_c.shape[1] - s_c.shape[1]
    if lead not in (0, 1) or l_c.shape[:1] + l_c.shape[2:] != s_c.shape[:1] + s_c.shape[2:]:
        raise ValueError(
            f"cannot align ε shapes: large {tuple(l_c.shape)} vs small {tuple(s_c.shape)} "
            "(need equal shapes, or the large model with one leading conditioning frame more)"
        )
    lc, lu = l_c[:, lead:], None if l_u is None else l_u[:, lead:]
    if cfg.mode == "pa":
        body = s_u + w * (s_c + g * lc - s_u)
    else:
        body = lu + w * (lc + g * s_c - lu)
    if lead == 0:
        return body
    return jnp.concatenate([_guided((l_c[:, :lead], l_u[:, :lead]), w), body], axis=1)


def _check_pair(small: ScoreModel, large: ScoreModel) -> None:
    try:
        assert_same_schedule(small.schedule, large.schedule)
    except ValueError as e:
        raise ValueError(f"cannot compose {small.name!r} with {large.name!r}: {e}") from None
    if tuple(small.latent_hw) != tuple(large.latent_hw):
        raise ValueError(
            f"cannot compose {small.name!r} with {large.name!r}: latent sizes differ, "
            f"{tuple(small.latent_hw)} vs {tuple(large.latent_hw)}"
        )
    if large.num_frames - small.num_frames not in (0, 1):
        raise ValueError(
            f"cannot compose {small.name!r} ({small.num_frames} frames) with {large.name!r} "
            f"({large.num_frames} frames): need equal frame counts, or the large model with one "
            "leading conditioning frame more"
        )


def _models_for(cfg: CompositionConfig, small: ScoreModel | None, large: ScoreModel | None):
    if cfg.uses_small and small is None:
        raise ValueError(f"composition mode {cfg.mode!r} needs the small (in-domain) model, got None")
    if cfg.uses_large and large is None:
        raise ValueError(f"composition mode {cfg.mode!r} needs the large (pretrained) model, got None")
    return (small if cfg.uses_small else None), (large if cfg.uses_large else None)


def composed_frames(cfg: CompositionConfig, small: ScoreModel | None, large: ScoreModel | None) -> int:
    """Frame count F of the state ``x_t`` (B, F, h, w, 4) that ``composed_eps_fn`` denoises."""
    small, large = _models_for(cfg, small, large)
    return large.num_frames if large is not None else small.num_frames


def composed_eps_fn(
    cfg: CompositionConfig, small: ScoreModel | None, large: ScoreModel | None
) -> tuple[EpsFn, bool]:
    """``(eps_fn, jittable)`` for the DDIM sampler (``ddim_sample(..., jit=jittable)``).

    ``eps_fn(x_t (B, F, h, w, 4), t (B,), cond)`` with ``cond = {"small": small_cond, "large":
    large_cond}`` (an unused model's entry may be absent). Models a mode does not use are ignored.
    Raises ValueError for a missing model, mismatched schedules, latent sizes or frame counts.
    """
    small, large = _models_for(cfg, small, large)
    if small is not None and large is not None:
        _check_pair(small, large)
    frames = composed_frames(cfg, small, large)
    hw = tuple((large or small).latent_hw)
    lead = frames - small.num_frames if small is not None else 0
    combine = jax.jit(compose, static_argnums=0)

    def eps_fn(x_t: jax.Array, t: jax.Array, cond: dict) -> jax.Array:
        if x_t.ndim != 5 or x_t.shape[1] != frames or tuple(x_t.shape[2:4]) != hw:
            raise ValueError(
                f"composed {cfg.mode!r} x_t must be (B, {frames}, {hw[0]}, {hw[1]}, C), got {tuple(x_t.shape)}"
            )
        for name, m in (("small", small), ("large", large)):
            if m is not None and (not isinstance(cond, dict) or name not in cond):
                raise UserError(f"composed {cfg.mode!r} score: cond has no {name!r} entry (the {m.name!r} model's "
                                f"cond); pass cond={{'small': ..., 'large': ...}} for the models the mode uses")
        return combine(cfg, *eps_pairs(cfg, small, large, x_t[:, lead:], x_t, t, cond))

    jittable = all(m.jittable for m in (small, large) if m is not None)
    return eps_fn, jittable


def sharded_score_model(replicas: Sequence[ScoreModel], mesh: Mesh) -> ScoreModel:
    """One ScoreModel over a replica per local device of ``mesh`` (a model JAX cannot trace, e.g.
    torch behind DLPack): ``x_t`` and ``t`` are split over the mesh, device i's rows go to
    ``replicas[i]`` with ``cond[i]`` (``cond``: a tuple of the replicas' conds, each for its
    device's rows), and the ε pairs come back split over the mesh. One replica on one device
    is the unsharded model."""
    first = replicas[0]
    if len(replicas) != len(local_devices(mesh)):
        raise ValueError(f"{len(replicas)} replicas of {first.name!r} for the {len(local_devices(mesh))} local devices")

    def pair_fn(x_t, t, cond):
        return map_shards(lambda i, x, tt: replicas[i].pair_fn(x, tt, cond[i]), mesh, x_t, t)

    return dataclasses.replace(first, pair_fn=pair_fn, jittable=False, cond_fn=None)


def indomain_score_model(model, params: Any, schedule: NoiseSchedule) -> ScoreModel:
    """The in-domain UNet (a2a_jax.models.indomain_unet) as a jittable ScoreModel.

    ``cond = {"frame": (B, h, w, 4), "text": (B, L, D)}``; one call on 2B rows, each sample's
    conditional row followed by its unconditional one (text zeroed, ``drop_text``), gives
    ``(eps_cond, eps_uncond)``. Interleaving keeps a batch split over devices local to each device.
    """
    from a2a_jax.models.indomain_unet import drop_text, eps_fn

    single = eps_fn(model, params, schedule)
    pairs = lambda c, u: jnp.stack([c, u], 1).reshape((-1,) + c.shape[1:])  # (B, ...) x 2 -> (2B, ...)

    @jax.jit
    def pair_fn(x_t, t, cond):
        eps = single(pairs(x_t, x_t), pairs(t, t), jax.tree.map(pairs, cond, drop_text(cond)))
        eps = eps.reshape((-1, 2) + eps.shape[1:])
        return eps[:, 0], eps[:, 1]

    c = model.config
    return ScoreModel(
        name="indomain",
        schedule=schedule,
        num_frames=c.frames,
        latent_hw=(c.latent_size, c.latent_size),
        pair_fn=pair_fn,
        jittable=True,
        cond_fn=jax.jit(single),
    )
