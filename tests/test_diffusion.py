"""Diffusion core: schedule, forward process, DDIM/DDPM steps, guidance, samplers on analytic scores."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from a2a_jax import rng
from a2a_jax.diffusion import (
    add_noise,
    assert_same_schedule,
    classifier_free_guidance,
    continued_denoising,
    ddim_sample,
    ddim_step,
    ddim_timesteps,
    ddpm_step,
    make_schedule,
)

SCHED = make_schedule()


@pytest.mark.parametrize("partitionable", [True, False])
def test_flat_normal_draw_equals_jax_random_normal(partitionable):
    """rng.normal draws flat and reshapes (fast to compile); the values are jax.random.normal's."""
    key = jax.random.key(3)
    with jax.threefry_partitionable(partitionable):
        for shape, dtype in [((), jnp.float32), ((5,), jnp.float32), ((2, 3, 8, 4, 4, 4), jnp.float32),
                             ((3, 5, 7), jnp.bfloat16)]:
            np.testing.assert_array_equal(np.asarray(rng.normal(key, shape, dtype)),
                                          np.asarray(jax.random.normal(key, shape, dtype)))
            assert rng.normal(key, shape, dtype).shape == shape
        jitted = jax.jit(lambda k: rng.normal(k, (2, 8, 4, 4, 4)))(key)
        np.testing.assert_array_equal(np.asarray(jitted), np.asarray(jax.random.normal(key, (2, 8, 4, 4, 4))))


def test_linear_schedule_is_animatediff_betas_and_matches_iterated_forward_process():
    betas = np.linspace(0.00085, 0.012, 1000)
    np.testing.assert_allclose(np.asarray(SCHED.betas), betas, rtol=1e-6)
    # Iterate q(x_t | x_{t-1}) = N(sqrt(1 - b_t) x_{t-1}, b_t): signal coefficient and variance.
    coef, var = np.cumprod(np.sqrt(1 - betas)), np.zeros(1000)
    for t in range(1000):
        var[t] = (1 - betas[t]) * (var[t - 1] if t else 0.0) + betas[t]
    np.testing.assert_allclose(np.asarray(SCHED.alphas_cumprod), coef**2, rtol=1e-5)
    np.testing.assert_allclose(1 - np.asarray(SCHED.alphas_cumprod), var, rtol=1e-5, atol=1e-7)
    scaled = make_schedule(kind="scaled_linear")
    np.testing.assert_allclose(np.asarray(scaled.betas), np.linspace(0.00085**0.5, 0.012**0.5, 1000) ** 2, rtol=1e-6)


def test_add_noise_matches_sampled_forward_chain():
    rng = np.random.default_rng(0)
    x0 = np.full(20000, 1.5)
    x = x0.copy()
    betas = np.asarray(SCHED.betas, np.float64)
    for t in range(400):
        x = np.sqrt(1 - betas[t]) * x + np.sqrt(betas[t]) * rng.standard_normal(x.shape)
    closed = np.asarray(add_noise(SCHED, jnp.asarray(x0, jnp.float32), jax.random.normal(jax.random.key(0), x0.shape), 399))
    assert abs(x.mean() - closed.mean()) < 0.03 and abs(x.std() - closed.std()) < 0.03
    a = float(SCHED.alphas_cumprod[399])
    assert abs(closed.mean() - np.sqrt(a) * 1.5) < 0.02 and abs(closed.std() - np.sqrt(1 - a)) < 0.02


def test_schedule_mismatch_is_refused_naming_the_field():
    assert_same_schedule(SCHED, make_schedule())
    with pytest.raises(ValueError, match="kind"):
        assert_same_schedule(SCHED, make_schedule(kind="scaled_linear"))
    with pytest.raises(ValueError, match="beta_end"):
        assert_same_schedule(SCHED, make_schedule(beta_end=0.02))
    tweaked = SCHED.replace(alphas_cumprod=SCHED.alphas_cumprod.at[10].add(1e-3))
    with pytest.raises(ValueError, match=r"alphas_cumprod\[10\]"):
        assert_same_schedule(SCHED, tweaked)
    with pytest.raises(ValueError, match="unknown schedule kind"):
        make_schedule(kind="cosine")


def test_ddim_eta1_between_consecutive_steps_is_the_ddpm_step():
    k1, k2, k3 = jax.random.split(jax.random.key(1), 3)
    x, eps, z = (jax.random.normal(k, (6, 2, 3, 3, 4)) for k in (k1, k2, k3))
    t = jnp.array([999, 700, 300, 50, 1, 0])
    ddim = ddim_step(SCHED, x, eps, t, t - 1, eta=1.0, noise=z, final_alpha_cumprod=1.0)
    ddpm = ddpm_step(SCHED, x, eps, t, noise=z)
    np.testing.assert_allclose(ddim, ddpm, rtol=1e-4, atol=1e-5)


def _gaussian_eps(mu, s):
    """Exact ε(x_t, t) for data x0 ~ N(mu, s²)."""

    def eps_fn(x, t, cond):
        a = SCHED.alphas_cumprod[t].reshape(-1, *([1] * (x.ndim - 1)))
        return jnp.sqrt(1 - a) * (x - jnp.sqrt(a) * mu) / (a * s**2 + 1 - a)

    return eps_fn


def test_samplers_with_exact_score_recover_the_data_distribution():
    mu, s = 0.7, 0.4
    eps_fn = _gaussian_eps(mu, s)
    x_T = jax.random.normal(jax.random.key(2), (8192, 1))
    run = jax.jit(lambda x, k, n, eta: ddim_sample(eps_fn, SCHED, x, None, num_steps=n, eta=eta, key=k,
                                                   set_alpha_to_one=True), static_argnums=(2, 3))
    # 1000 steps: the discretisation error is small (25 steps give std 0.37, converging with steps);
    # the mean sits ~0.01 low because x_T ~ N(0, I) ignores sqrt(alphas_cumprod[999]) * mu.
    for eta in (0.0, 1.0):
        x0 = np.asarray(run(x_T, jax.random.key(3), 1000, eta))
        assert abs(x0.mean() - mu) < 0.025 and abs(x0.std() - s) < 0.01, (eta, x0.mean(), x0.std())

    def ddpm_chain(x, key):
        def body(x, tk):
            t, k = tk
            tt = jnp.full((x.shape[0],), t)
            return ddpm_step(SCHED, x, eps_fn(x, tt, None), tt, jax.random.normal(k, x.shape)), None

        ts = jnp.arange(999, -1, -1)
        return jax.lax.scan(body, x, (ts, jax.random.split(key, 1000)))[0]

    x0 = np.asarray(jax.jit(ddpm_chain)(x_T, jax.random.key(4)))
    assert abs(x0.mean() - mu) < 0.025 and abs(x0.std() - s) < 0.01, (x0.mean(), x0.std())


def test_continued_denoising_with_exact_score_of_a_single_clip_returns_it():
    clip = jax.random.normal(jax.random.key(5), (1, 2, 4, 4, 4))
    eps_fn = lambda x, t, c: (x - jnp.sqrt(SCHED.alphas_cumprod[t])[:, None, None, None, None] * clip) / jnp.sqrt(
        1 - SCHED.alphas_cumprod[t]
    )[:, None, None, None, None]
    out, noised = continued_denoising(eps_fn, SCHED, clip, None, key=jax.random.key(6), noise_level=700, num_steps=10)
    np.testing.assert_allclose(out, clip, atol=1e-4)
    assert float(jnp.mean((noised - clip) ** 2)) > 0.5


def test_classifier_free_guidance_weight_one_is_conditional_and_zero_unconditional():
    def eps_fn(x, t, cond):
        return 0.5 * x + cond["text"].mean(axis=(1, 2))[:, None, None, None, None] + cond["frame"][:, None]

    x = jax.random.normal(jax.random.key(7), (3, 2, 4, 4, 4))
    cond = {"frame": jax.random.normal(jax.random.key(8), (3, 4, 4, 4)), "text": jnp.ones((3, 5, 8)) * 2.0}
    t = jnp.array([10, 500, 900])
    null = lambda c: {**c, "text": jnp.zeros_like(c["text"])}
    e_c, e_u = eps_fn(x, t, cond), eps_fn(x, t, null(cond))
    np.testing.assert_allclose(classifier_free_guidance(eps_fn, 1.0, null)(x, t, cond), e_c, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(classifier_free_guidance(eps_fn, 0.0, null)(x, t, cond), e_u, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(classifier_free_guidance(eps_fn, 2.5, null)(x, t, cond), e_u + 2.5 * (e_c - e_u), rtol=1e-5, atol=1e-5)
    # default null cond zeros every leaf
    np.testing.assert_allclose(classifier_free_guidance(eps_fn, 0.0)(x, t, cond), 0.5 * x, rtol=1e-6, atol=1e-6)


def test_sampler_argument_errors():
    with pytest.raises(ValueError, match="visits t=1000"):
        ddim_timesteps(1000, 1000, spacing="leading", steps_offset=1)
    with pytest.raises(ValueError, match="num_steps"):
        ddim_timesteps(1000, 0)
    with pytest.raises(ValueError, match="spacing"):
        ddim_timesteps(1000, 25, spacing="karras")
    with pytest.raises(ValueError, match="PRNG key"):
        ddim_sample(lambda x, t, c: x, SCHED, jnp.zeros((1, 2)), None, eta=1.0)
    with pytest.raises(ValueError, match="noise_level"):
        continued_denoising(lambda x, t, c: x, SCHED, jnp.zeros((1, 2)), None, key=jax.random.key(0), noise_level=1000)


@pytest.mark.parametrize("spacing", ["linspace", "leading", "trailing"])
def test_schedule_timesteps_and_ddim_step_match_diffusers(spacing):
    torch = pytest.importorskip("torch")
    diffusers = pytest.importorskip("diffusers")
    torch.set_num_threads(1)
    # AnimateDiff's scheduler as the official Adapt2Act code configures it (SD 1.5 config overridden).
    ref = diffusers.DDIMScheduler(
        num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012, beta_schedule="linear", clip_sample=False,
        set_alpha_to_one=False, steps_offset=1, timestep_spacing=spacing, prediction_type="epsilon",
    )
    np.testing.assert_allclose(np.asarray(SCHED.alphas_cumprod), ref.alphas_cumprod.numpy(), rtol=2e-6, atol=2e-7)
    for n in (10, 25, 50):
        ref.set_timesteps(n)
        ts, prev = ddim_timesteps(1000, n, spacing=spacing, steps_offset=1)
        np.testing.assert_array_equal(ts, ref.timesteps.numpy())
    x = np.random.default_rng(0).standard_normal((1, 4, 2, 4, 4)).astype(np.float32)  # torch (B, C, F, h, w)
    eps = np.random.default_rng(1).standard_normal(x.shape).astype(np.float32)
    z = np.random.default_rng(2).standard_normal(x.shape).astype(np.float32)
    to_jax = lambda a: jnp.asarray(a.transpose(0, 2, 3, 4, 1))  # -> (B, F, h, w, C)
    final = SCHED.alphas_cumprod[0]
    for i in (0, 12, 24):
        t, tp = int(ts[i]), int(prev[i])
        for eta in (0.0, 1.0):
            want = ref.step(torch.from_numpy(eps), t, torch.from_numpy(x), eta=eta,
                            variance_noise=torch.from_numpy(z)).prev_sample.numpy()
            got = ddim_step(SCHED, to_jax(x), to_jax(eps), t, tp, eta=eta, noise=to_jax(z), final_alpha_cumprod=final)
            np.testing.assert_allclose(np.asarray(got), want.transpose(0, 2, 3, 4, 1), rtol=1e-4, atol=1e-5)


def test_lcm_sampler_equals_diffusers_lcm_scheduler_step_with_the_same_noise():
    torch = pytest.importorskip("torch")
    diffusers = pytest.importorskip("diffusers")
    from a2a_jax.diffusion import lcm_sample, lcm_timesteps

    # AnimateLCM's scheduler: LCMScheduler from SD 1.5's scheduler config with linear betas (official).
    sched = diffusers.LCMScheduler(beta_start=0.00085, beta_end=0.012, beta_schedule="linear", set_alpha_to_one=False,
                                   steps_offset=1)
    for n in (1, 4, 6):
        sched.set_timesteps(n)
        np.testing.assert_array_equal(lcm_timesteps(1000, n), sched.timesteps.numpy())
    np.testing.assert_array_equal(lcm_timesteps(1000, 4), [999, 759, 499, 259])

    eps_fn = lambda x, t, c: jnp.tanh(x) * c + 1e-4 * t.astype(jnp.float32).reshape(-1, 1, 1)  # (B, 5, 3)
    cond = jnp.array([0.5, -0.8]).reshape(2, 1, 1)
    gen = torch.Generator().manual_seed(0)
    x_T = torch.randn((2, 5, 3), generator=gen)
    noise = torch.stack([torch.randn((2, 5, 3), generator=gen) for _ in range(3)])
    sched.set_timesteps(4)
    step_gen = torch.Generator().manual_seed(0)  # LCMScheduler.step draws the same noise from its generator
    x = torch.randn((2, 5, 3), generator=step_gen)
    for t in sched.timesteps:
        eps = torch.from_numpy(np.asarray(eps_fn(jnp.asarray(x.numpy()), jnp.full((2,), int(t)), cond)))
        x = sched.step(eps, t, x, generator=step_gen).prev_sample
    ours = lcm_sample(eps_fn, SCHED, jnp.asarray(x_T.numpy()), cond, num_steps=4, noise=jnp.asarray(noise.numpy()))
    np.testing.assert_allclose(np.asarray(ours), x.numpy(), rtol=1e-5, atol=1e-5)
    jitted = jax.jit(lambda x0, c: lcm_sample(eps_fn, SCHED, x0, c, num_steps=4, noise=jnp.asarray(noise.numpy())))
    np.testing.assert_allclose(np.asarray(jitted(jnp.asarray(x_T.numpy()), cond)), np.asarray(ours), atol=3e-5)
    # the re-noising matters: other noise, another sample; one step is the boundary-condition estimate
    other = lcm_sample(eps_fn, SCHED, jnp.asarray(x_T.numpy()), cond, num_steps=4, key=jax.random.key(1))
    assert float(jnp.abs(other - ours).max()) > 1e-2
    with pytest.raises(ValueError, match="pass key"):
        lcm_sample(eps_fn, SCHED, jnp.asarray(x_T.numpy()), cond, num_steps=4)
    with pytest.raises(ValueError, match="original_steps=50"):
        lcm_timesteps(1000, 51)


def test_velocity_matches_diffusers_get_velocity_and_gives_back_eps():
    torch = pytest.importorskip("torch")
    diffusers = pytest.importorskip("diffusers")
    from a2a_jax.diffusion.sampling import eps_from_velocity, velocity

    ref = diffusers.DDPMScheduler(num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012, beta_schedule="linear")
    rng = np.random.default_rng(0)
    x0, eps = (rng.standard_normal((3, 2, 4, 4, 4)).astype(np.float32) for _ in range(2))
    t = np.array([0, 500, 999])
    want = ref.get_velocity(torch.from_numpy(x0), torch.from_numpy(eps), torch.from_numpy(t)).numpy()
    v = velocity(SCHED, jnp.asarray(x0), jnp.asarray(eps), jnp.asarray(t))
    np.testing.assert_allclose(np.asarray(v), want, rtol=1e-5, atol=1e-6)
    x_t = add_noise(SCHED, jnp.asarray(x0), jnp.asarray(eps), jnp.asarray(t))
    np.testing.assert_allclose(np.asarray(eps_from_velocity(SCHED, x_t, v, jnp.asarray(t))), eps, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("prediction", ["epsilon", "v_prediction"])
def test_diffusion_loss_targets_and_min_snr_weights_by_hand(prediction):
    """A network that outputs 0: the loss is the min-SNR-weighted mean square of the target drawn
    from the same key (ε, or v = sqrt(ᾱ) ε − sqrt(1 − ᾱ) x0), weights min(SNR, γ)/SNR for ε and
    min(SNR, γ)/(SNR + 1) for v; without γ the plain mean."""
    from a2a_jax.diffusion.loss import diffusion_loss
    from a2a_jax.diffusion.sampling import velocity

    x0 = jax.random.normal(jax.random.key(3), (6, 2, 4, 4, 4))
    key = jax.random.key(7)
    k_t, k_noise = jax.random.split(key)  # the loss's own draws
    t = jax.random.randint(k_t, (6,), 0, SCHED.num_train_timesteps)
    noise = jax.random.normal(k_noise, x0.shape)
    target = noise if prediction == "epsilon" else velocity(SCHED, x0, noise, t)
    per = jnp.mean(target ** 2, axis=(1, 2, 3, 4))
    a = SCHED.alphas_cumprod[t]
    snr = a / (1 - a)
    weight = jnp.minimum(snr, 5.0) / (snr if prediction == "epsilon" else snr + 1)
    zero = lambda x, t, c: jnp.zeros_like(x)
    got = diffusion_loss(zero, SCHED, x0, None, key, min_snr_gamma=5.0, prediction=prediction)
    np.testing.assert_allclose(float(got), float(jnp.mean(per * weight)), rtol=1e-5)
    plain = diffusion_loss(zero, SCHED, x0, None, key, prediction=prediction)
    np.testing.assert_allclose(float(plain), float(jnp.mean(per)), rtol=1e-5)
    assert abs(float(got) - float(plain)) > 1e-3  # the weights matter
    with pytest.raises(ValueError, match="prediction must be one of"):
        diffusion_loss(zero, SCHED, x0, None, key, prediction="x0")
