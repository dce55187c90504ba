"""Score composition: the six modes against a NumPy evaluation of paper eqs. 2-3, refusals, and
the jit (lax.scan) vs Python-loop DDIM samplers."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax.composition import (
    MODES,
    CompositionConfig,
    ScoreModel,
    compose,
    composed_eps_fn,
    composed_frames,
    indomain_score_model,
)
from a2a_jax.diffusion import ddim_sample, make_schedule
from a2a_jax.models import IndomainUNet, IndomainUNetConfig, drop_text, eps_fn, init_params

SCHED = make_schedule()
RNG = np.random.default_rng(0)


def _eps(shape):
    return RNG.standard_normal(shape).astype(np.float32)


def _numpy_reference(mode, w, g, S_c, S_u, L_c, L_u):
    """Paper eq. 2 (pa), eq. 3 (ipa), CFG otherwise, in float64; L may lead by one frame."""
    S_c, S_u, L_c, L_u = (None if a is None else np.asarray(a, np.float64) for a in (S_c, S_u, L_c, L_u))
    if mode in ("vanilla", "finetune", "dreambooth"):
        return L_u + w * (L_c - L_u)
    if mode == "indomain":
        return S_u + w * (S_c - S_u)
    lead = L_c.shape[1] - S_c.shape[1]
    head = [L_u[:, :lead] + w * (L_c[:, :lead] - L_u[:, :lead])] if lead else []
    Lc, Lu = L_c[:, lead:], L_u[:, lead:]
    body = S_u + w * (S_c + g * Lc - S_u) if mode == "pa" else Lu + w * (Lc + g * S_c - Lu)
    return np.concatenate(head + [body], axis=1)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("lead", [0, 1])
def test_each_mode_equals_numpy_eqs_2_and_3(mode, lead):
    shape_s = (3, 4, 5, 6, 4)
    shape_l = (3, 4 + lead, 5, 6, 4)
    S_c, S_u, L_c, L_u = _eps(shape_s), _eps(shape_s), _eps(shape_l), _eps(shape_l)
    for cfg in (CompositionConfig(mode), CompositionConfig(mode, guidance=4.0)):
        w, g = cfg.guidance_scale, cfg.strength
        got = compose(cfg, (jnp.asarray(S_c), jnp.asarray(S_u)), (jnp.asarray(L_c), jnp.asarray(L_u)))
        want = _numpy_reference(mode, w, g, S_c, S_u, L_c, L_u)
        assert got.dtype == jnp.float32 and got.shape == want.shape
        np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-5)
    if mode in ("pa", "ipa"):
        cfg = CompositionConfig(mode, guidance=1.7, prior_strength=0.3)
        got = compose(cfg, (S_c, S_u), (L_c, L_u))
        np.testing.assert_allclose(np.asarray(got), _numpy_reference(mode, 1.7, 0.3, S_c, S_u, L_c, L_u), rtol=1e-5, atol=1e-5)


def test_paper_defaults_and_the_official_form_agree():
    assert [CompositionConfig(m).guidance_scale for m in MODES] == [2.5, 2.5, 2.5, 2.5, 7.5, 2.5]
    assert CompositionConfig("pa").strength == 0.1 and CompositionConfig("ipa").strength == 0.5
    assert CompositionConfig("vanilla").strength == 0.0
    # Official code: adapted = lead_c + γ·other_c; eps = lead_u + w·(adapted − lead_u). Same as eq. 2/3.
    S_c, S_u, L_c, L_u = (_eps((2, 3, 4, 4, 4)) for _ in range(4))
    for mode, (lead_c, lead_u, other_c) in {"pa": (S_c, S_u, L_c), "ipa": (L_c, L_u, S_c)}.items():
        cfg = CompositionConfig(mode)
        official = lead_u + cfg.guidance_scale * ((lead_c + cfg.strength * other_c) - lead_u)
        np.testing.assert_allclose(np.asarray(compose(cfg, (S_c, S_u), (L_c, L_u))), official, rtol=1e-5, atol=1e-5)
    # pa and ipa differ (γ weights different models), so a swapped implementation would fail above.
    assert not np.allclose(compose(CompositionConfig("pa"), (S_c, S_u), (L_c, L_u)),
                           compose(CompositionConfig("ipa"), (S_c, S_u), (L_c, L_u)))


def test_config_refusals():
    with pytest.raises(ValueError, match="unknown composition mode 'cfg'"):
        CompositionConfig("cfg")
    with pytest.raises(ValueError, match="prior_strength=0.3 given for mode 'vanilla'"):
        CompositionConfig("vanilla", prior_strength=0.3)
    pair = (jnp.zeros((1, 2, 3, 3, 4)),) * 2
    with pytest.raises(ValueError, match="'pa' needs the large"):
        compose(CompositionConfig("pa"), pair, None)
    with pytest.raises(ValueError, match="'indomain' needs the small"):
        compose(CompositionConfig("indomain"), None, pair)
    with pytest.raises(ValueError, match=r"cannot align ε shapes: large \(1, 4, 3, 3, 4\)"):
        compose(CompositionConfig("ipa"), pair, (jnp.zeros((1, 4, 3, 3, 4)),) * 2)


def _linear_model(name, frames, hw=(4, 4), schedule=SCHED, scale=0.5, jittable=True):
    """A ScoreModel with a closed-form pair_fn: eps_c = scale·x + text bias, eps_u = scale·x."""

    def pair_fn(x, t, cond):
        tb = (t.astype(jnp.float32) / 1000.0).reshape(-1, 1, 1, 1, 1)
        return scale * x + cond["bias"] * tb, scale * x - 0.1 * tb

    return ScoreModel(name, schedule, frames, hw, pair_fn, jittable)


def test_composed_eps_fn_refuses_mismatches_naming_both_values():
    small, large = _linear_model("small", 8), _linear_model("large", 9)
    with pytest.raises(ValueError, match="'pa' needs the large"):
        composed_eps_fn(CompositionConfig("pa"), small, None)
    with pytest.raises(ValueError, match="'vanilla' needs the large"):
        composed_eps_fn(CompositionConfig("vanilla"), small, None)
    with pytest.raises(ValueError, match="'indomain' needs the small"):
        composed_eps_fn(CompositionConfig("indomain"), None, large)
    other = _linear_model("large", 9, schedule=make_schedule(beta_end=0.02))
    with pytest.raises(ValueError, match="'small' with 'large'.*beta_end: 0.012 vs 0.02"):
        composed_eps_fn(CompositionConfig("ipa"), small, other)
    scaled = _linear_model("large", 9, schedule=make_schedule(kind="scaled_linear"))
    with pytest.raises(ValueError, match="kind: 'linear' vs 'scaled_linear'"):
        composed_eps_fn(CompositionConfig("pa"), small, scaled)
    with pytest.raises(ValueError, match=r"latent sizes differ, \(4, 4\) vs \(8, 8\)"):
        composed_eps_fn(CompositionConfig("pa"), small, _linear_model("large", 9, hw=(8, 8)))
    with pytest.raises(ValueError, match=r"\(8 frames\) with 'large' \(16 frames\)"):
        composed_eps_fn(CompositionConfig("ipa"), small, _linear_model("large", 16))
    with pytest.raises(ValueError, match=r"\(8 frames\) with 'large' \(7 frames\)"):
        composed_eps_fn(CompositionConfig("ipa"), small, _linear_model("large", 7))
    fn, _ = composed_eps_fn(CompositionConfig("ipa"), small, large)
    with pytest.raises(ValueError, match=r"x_t must be \(B, 9, 4, 4, C\), got \(1, 8, 4, 4, 4\)"):
        fn(jnp.zeros((1, 8, 4, 4, 4)), jnp.zeros((1,), jnp.int32), {})
    # Single-model modes ignore the other model entirely (no compatibility needed).
    fn, jittable = composed_eps_fn(CompositionConfig("vanilla"), small, other)
    assert jittable and composed_frames(CompositionConfig("vanilla"), small, other) == 9


def test_composed_eps_fn_aligns_the_conditioning_frame_and_feeds_each_model_its_cond():
    small, large = _linear_model("small", 3, scale=0.5), _linear_model("large", 4, scale=-0.3)
    cfg = CompositionConfig("pa", guidance=2.0, prior_strength=0.25)
    fn, jittable = composed_eps_fn(cfg, small, large)
    assert jittable and composed_frames(cfg, small, large) == 4
    x = jnp.asarray(_eps((2, 4, 4, 4, 4)))
    t = jnp.array([900, 100], jnp.int32)
    cond = {"small": {"bias": jnp.full((2, 1, 1, 1, 1), 1.0)}, "large": {"bias": jnp.full((2, 1, 1, 1, 1), -2.0)}}
    S = small.pair_fn(x[:, 1:], t, cond["small"])
    L = large.pair_fn(x, t, cond["large"])
    want = _numpy_reference("pa", 2.0, 0.25, *S, *L)
    np.testing.assert_allclose(np.asarray(fn(x, t, cond)), want, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(jax.jit(fn)(x, t, cond)), want, rtol=1e-5, atol=1e-5)
    # A torch-backed large model makes the composition non-jittable.
    assert composed_eps_fn(cfg, small, _linear_model("large", 4, jittable=False))[1] is False


@pytest.mark.parametrize("mode,lead,paired", [("pa", 0, {"small"}), ("pa", 1, {"small", "large"}),
                                               ("ipa", 0, {"large"}), ("ipa", 1, {"large"})])
def test_a_model_whose_unconditional_eps_no_term_reads_gives_its_conditional_alone(mode, lead, paired):
    calls = []

    def recorded(name, frames, scale):
        base = _linear_model(name, frames, scale=scale)

        def pair_fn(x, t, c):
            calls.append((name, "pair"))
            return base.pair_fn(x, t, c)

        def cond_fn(x, t, c):
            calls.append((name, "cond"))
            return base.pair_fn(x, t, c)[0]

        return dataclasses.replace(base, pair_fn=pair_fn, cond_fn=cond_fn)

    small, large = recorded("small", 3, 0.5), recorded("large", 3 + lead, -0.3)
    cfg = CompositionConfig(mode)
    fn, _ = composed_eps_fn(cfg, small, large)
    x = jnp.asarray(_eps((2, 3 + lead, 4, 4, 4)))
    t = jnp.array([900, 100], jnp.int32)
    cond = {"small": {"bias": jnp.full((2, 1, 1, 1, 1), 1.0)}, "large": {"bias": jnp.full((2, 1, 1, 1, 1), -2.0)}}
    got = fn(x, t, cond)
    calls_made = set(calls)
    S, L = small.pair_fn(x[:, lead:], t, cond["small"]), large.pair_fn(x, t, cond["large"])
    want = _numpy_reference(mode, cfg.guidance_scale, cfg.strength, *S, *L)
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-5)
    assert calls_made == {(n, "pair") for n in paired} | {(n, "cond") for n in {"small", "large"} - paired}


@pytest.mark.parametrize("eta", [0.0, 1.0])
def test_jit_and_python_loop_samplers_give_the_same_samples(eta):
    small, large = _linear_model("small", 3, scale=0.5), _linear_model("large", 4, scale=-0.3)
    fn, _ = composed_eps_fn(CompositionConfig("ipa"), small, large)
    x_T = jax.random.normal(jax.random.key(1), (2, 4, 4, 4, 4))
    cond = {"small": {"bias": jnp.ones((2, 1, 1, 1, 1))}, "large": {"bias": -jnp.ones((2, 1, 1, 1, 1))}}
    kw = dict(num_steps=10, eta=eta, key=jax.random.key(2))
    jitted = jax.jit(lambda x, c: ddim_sample(fn, SCHED, x, c, **kw))(x_T, cond)
    looped = ddim_sample(fn, SCHED, x_T, cond, jit=False, **kw)
    assert float(jnp.abs(jitted - x_T).max()) > 0.1
    np.testing.assert_allclose(np.asarray(looped), np.asarray(jitted), rtol=1e-5, atol=1e-5)


def test_indomain_score_model_pair_is_conditional_and_text_dropped_calls():
    c = IndomainUNetConfig(frames=2, latent_size=8, model_channels=8, num_res_blocks=1, channel_mult=(1, 2),
                           attention_resolutions=(2,), head_channels=8, norm_groups=4, text_dim=16, max_text_len=8,
                           resampler_depth=1, resampler_latents=4, resampler_heads=2, resampler_head_dim=8)
    model = IndomainUNet(c)
    params = init_params(model, jax.random.key(0), text_len=5)
    sm = indomain_score_model(model, params, SCHED)
    assert (sm.name, sm.num_frames, sm.latent_hw, sm.jittable) == ("indomain", 2, (8, 8), True)
    k = jax.random.split(jax.random.key(3), 3)
    x = jax.random.normal(k[0], (2, 2, 8, 8, 4))
    cond = {"frame": jax.random.normal(k[1], (2, 8, 8, 4)), "text": jax.random.normal(k[2], (2, 5, 16))}
    t = jnp.array([10, 700], jnp.int32)
    eps_c, eps_u = sm.pair_fn(x, t, cond)
    single = eps_fn(model, params, SCHED)
    np.testing.assert_allclose(eps_c, single(x, t, cond), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(eps_u, single(x, t, drop_text(cond)), rtol=1e-4, atol=1e-5)
    assert float(jnp.abs(eps_c - eps_u).max()) > 1e-4
    np.testing.assert_allclose(sm.conditional(x, t, cond), eps_c, rtol=1e-4, atol=1e-5)  # one call on B rows
    # indomain mode = CFG on the small model, through the same composed path the planner uses.
    fn, jittable = composed_eps_fn(CompositionConfig("indomain"), sm, None)
    np.testing.assert_allclose(fn(x, t, {"small": cond}), eps_u + 2.5 * (eps_c - eps_u), rtol=1e-4, atol=1e-5)


def test_mode_table_is_the_one_source_of_labels_models_and_defaults():
    from a2a_jax.composition import MODE_TABLE
    from a2a_jax.eval.rl_tables import METHOD_NAMES

    assert [m.name for m in MODE_TABLE] == list(MODES)
    for m in MODE_TABLE:
        cfg = CompositionConfig(m.name)
        assert (cfg.uses_small, cfg.uses_large, cfg.guidance_scale, cfg.strength) == (
            m.small, m.large, m.guidance, m.prior_strength or 0.0)
        assert METHOD_NAMES[m.name] == m.label
    assert [m.name for m in MODE_TABLE if m.small and m.large] == ["pa", "ipa"]
    with pytest.raises(ValueError, match=r"only \('pa', 'ipa'\) compose two models"):
        CompositionConfig("vanilla", prior_strength=0.3)
