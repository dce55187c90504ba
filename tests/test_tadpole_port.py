"""Video-TADPoLe through the real AnimateDiff port (tiny checkpoint saved and loaded from disk):
``reward_source_from_config`` wires the VAE, the prompt cond and the UNet pair so that the
rewards equal the formula evaluated on the port's own calls."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("diffusers")
pytest.importorskip("transformers")
torch.set_num_threads(1)

from a2a_jax.composition import CompositionConfig  # noqa: E402
from a2a_jax.diffusion.sampling import add_noise  # noqa: E402
from a2a_jax.pretrained import AnimateDiffConfig  # noqa: E402
from a2a_jax.rewards.source import RewardConfig, reward_source_from_config  # noqa: E402
from a2a_jax.rewards.tadpole import TadpoleConfig, episode_noise, tadpole_rewards, window_ends  # noqa: E402
from ports.tiny_checkpoints import build_tiny_animatediff  # noqa: E402

N, S, L = 4, 2, 9  # context, stride, steps


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    return build_tiny_animatediff(tmp_path_factory.mktemp("tiny_ad"))


def _source(paths, prompt=""):
    large = AnimateDiffConfig(**paths, dtype="float32", device="cpu", latent_size=8)  # every path field: no paper-stack defaults
    cfg = RewardConfig(source="tadpole", composition=CompositionConfig("vanilla"), large=large, prompt=prompt,
                       tadpole=TadpoleConfig(N, S, noise_level=700, alignment_scale=1000.0, recon_scale=1000.0,
                                             windows_per_call=len(window_ends(L, N, S))))
    return reward_source_from_config(cfg, "door-open"), cfg


def test_rewards_through_the_animatediff_port(paths):
    source, cfg = _source(paths)
    frames = np.random.default_rng(0).integers(0, 256, (2, L + 1, 16, 16, 3), dtype=np.uint8)
    latents = jnp.stack([source.encode(frames[:, i]) for i in range(L + 1)], 1)
    assert latents.shape == (2, L + 1, 8, 8, 4)
    success = jnp.zeros((2, L))
    t, noise = episode_noise(cfg.tadpole, jax.random.key(0), 2, len(window_ends(L, N, S)), (8, 8, 4))
    got = np.asarray(tadpole_rewards(source.model, cfg.tadpole, latents, success, t, noise))
    # The formula on the port's own calls. The reference makes the same model calls as the batched
    # path (one call per episode with all its windows: windows_per_call = W), so both see the same
    # float32 rounding: batching windows otherwise changes torch's results by ~1e-5, which symlog's
    # slope of 1,000 at 0 lifts to ~1e-4 in the reward, machine-dependently.
    ends = window_ends(L, N, S)
    idx = np.stack([np.arange(e - N + 2, e + 2) for e in ends])  # (W, N) frame indices
    want = np.zeros((2, L))
    for b in range(2):
        x0, eps0 = latents[b, idx], noise[b]  # (W, N, h, w, 4)
        tb = jnp.repeat(t[b:b + 1], len(ends))
        x_t = add_noise(source.model.schedule, x0, eps0, tb)
        eps_c, eps_u = source.model.pair_fn(x_t, tb, source.model.make_cond(latents[b, idx[:, 0] - 1]))
        mse = lambda d: np.asarray(jnp.mean(d ** 2, axis=(2, 3, 4)))
        align, rec = mse(eps_c - eps_u), mse(eps_u - eps0) - mse(eps_c - eps0)
        score = np.sign(1000 * align) * np.log1p(np.abs(1000 * align)) + np.sign(1000 * rec) * np.log1p(np.abs(1000 * rec))
        total, count = np.zeros(L), np.zeros(L)
        for w in range(len(ends)):
            for k, step in enumerate(idx[w] - 1):
                if step >= 0:
                    total[step] += score[w, k]
                    count[step] += 1
        want[b] = total / count
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    other, _ = _source(paths, prompt="a robot arm closing a window")
    changed = np.asarray(tadpole_rewards(other.model, cfg.tadpole, latents, success, t, noise))
    assert np.abs(changed - got).max() > 1e-3  # the prompt reaches the model


def test_missing_model_folders_are_named(paths):
    with pytest.raises(ValueError, match="reward.large.base"):
        reward_source_from_config(RewardConfig(source="tadpole"), "door-open")
    with pytest.raises(ValueError, match="reward.indomain_dir"):
        reward_source_from_config(RewardConfig(source="tadpole", composition=CompositionConfig("ipa")), "door-open")
