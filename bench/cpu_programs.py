"""The miniature's heaviest programs on one CPU core, each variant compiled in this one process and
timed round by round in turn (a shared CPU's load moves between processes; the fastest round counts):

* the UNet training step, of the CPU size's in-domain model (batch 8) and of the stand-in prior at
  the finetune's batch 4, with XLA's older CPU fusion emitters (``a2a_jax.setup()``'s process default
  on jaxlib < 0.11, for MJX) and the newer ones (``runtime.unet_train_compiler_options``, what the
  step uses);
* a 10-step DDIM plan of 4 envs with PA and IPA, each model called for its ε pair (2B rows) or
  through ``composition.eps_pairs`` (ε_c alone, B rows, where no term of the mode reads ε_u);
* a normal draw of TADPoLe's noise shape (envs, windows, frames, h, w, 4) by ``jax.random.normal``
  and by ``a2a_jax.rng.normal`` (the same values, drawn flat).

    taskset -c 0 python bench/cpu_programs.py     # the miniature's sizes (about 6 min)
    python bench/cpu_programs.py --tiny           # tiny models (about 2 min: every compile uncached)
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")  # one core, as a quickstart worker
os.environ.setdefault("JAX_ENABLE_COMPILATION_CACHE", "false")  # compile s: XLA's own, not a cache read

import a2a_jax  # noqa: E402

a2a_jax.setup()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from a2a_jax.composition import CompositionConfig, composed_eps_fn, indomain_score_model  # noqa: E402
from a2a_jax.config import load_config  # noqa: E402
from a2a_jax.diffusion import ddim_sample  # noqa: E402
from a2a_jax.diffusion.schedule import schedule_from_config  # noqa: E402
from a2a_jax.models.indomain_unet import init_params  # noqa: E402
from a2a_jax.tables import markdown_table  # noqa: E402
from a2a_jax.train.indomain import IndomainTrainConfig, indomain_model, init_key, init_state, train_step  # noqa: E402
from a2a_jax.train.prior import PriorConfig, PriorTrainConfig, indomain_train_config  # noqa: E402


def fastest_rounds(calls: dict, rounds: int) -> dict[str, float]:
    """``{name: fastest seconds}`` of ``calls`` (name -> zero-argument function), one call of each in turn per round."""
    times = {name: [] for name in calls}
    for _ in range(rounds):
        for name, fn in calls.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            times[name].append(time.perf_counter() - t0)
    return {name: min(ts) for name, ts in times.items()}


def train_step_rows(what: str, cfg: IndomainTrainConfig, rounds: int) -> list[list[str]]:
    """The training step of ``cfg`` compiled with the older and the newer CPU fusion emitters."""
    model = indomain_model(cfg)
    c, text_len, rng = model.config, cfg.data.synthetic_text_len, np.random.default_rng(0)
    latents = jnp.asarray(rng.standard_normal((64, c.frames + 1, c.latent_size, c.latent_size, 4), np.float32))
    text = jnp.asarray(rng.standard_normal((64, text_len, c.text_dim), np.float32))
    schedule = schedule_from_config(cfg.schedule)
    state = init_state(init_key(0), model=model, optim=cfg.optim, text_len=text_len)
    args = (latents, text, schedule, np.int32(0))
    lowered = train_step.lower(state, *args, model=model, optim=cfg.optim, batch_size=cfg.batch_size,
                               text_drop_prob=cfg.text_drop_prob, min_snr_gamma=cfg.min_snr_gamma)
    compiled, compile_s, states = {}, {}, {}
    for name, newer in (("older emitters", False), ("newer emitters", True)):
        t0 = time.perf_counter()
        compiled[name] = lowered.compile(compiler_options={"xla_cpu_use_fusion_emitters": newer})
        compile_s[name] = time.perf_counter() - t0
        states[name] = jax.tree.map(jnp.copy, state)

    def step(name):
        def call():
            states[name] = compiled[name](states[name], *args)[0]
            return states[name]
        return call

    best = fastest_rounds({name: step(name) for name in compiled}, rounds)
    return [[f"{what} train step (batch {cfg.batch_size})", name, f"{compile_s[name]:.1f}", f"{best[name]:.3f}"]
            for name in compiled]


def plan_rows(small_cfg: IndomainTrainConfig, prior_cfg: PriorConfig, rounds: int, envs: int = 4) -> list[list[str]]:
    """10-step DDIM plans of PA and IPA: every model's ε pair against ``eps_pairs``."""
    schedule = schedule_from_config(prior_cfg.schedule)
    small_model = indomain_model(small_cfg)
    large_model = indomain_model(dataclasses.replace(small_cfg, model=prior_cfg.model))
    small = indomain_score_model(small_model, init_params(small_model, jax.random.key(1), text_len=4), schedule)
    large = indomain_score_model(large_model, init_params(large_model, jax.random.key(2), text_len=prior_cfg.text_len),
                                 schedule)
    s, p = small_cfg.model, prior_cfg.model
    cond = {name: {"frame": jnp.zeros((envs, m.latent_size, m.latent_size, 4)), "text": jnp.ones((envs, n, m.text_dim))}
            for name, m, n in (("small", s, 4), ("large", p, prior_cfg.text_len))}
    x_T = jax.random.normal(jax.random.key(0), (envs, p.frames, p.latent_size, p.latent_size, 4))
    rows = []
    for mode in ("pa", "ipa"):
        variants = {"ε pair of each model": (dataclasses.replace(small, cond_fn=None), dataclasses.replace(large, cond_fn=None)),
                    "eps_pairs": (small, large)}
        calls, compile_s, samples = {}, {}, {}
        for name, (sm, lg) in variants.items():
            eps, _ = composed_eps_fn(CompositionConfig(mode), sm, lg)
            plan = jax.jit(lambda x, c, eps=eps: ddim_sample(eps, schedule, x, c, num_steps=10))
            t0 = time.perf_counter()
            samples[name] = jax.block_until_ready(plan(x_T, cond))
            compile_s[name] = time.perf_counter() - t0
            calls[name] = lambda plan=plan: plan(x_T, cond)
        best = fastest_rounds(calls, rounds)
        diff = float(jnp.abs(samples["eps_pairs"] - samples["ε pair of each model"]).max())
        rows += [[f"{mode.upper()} plan ({envs} envs, 10 DDIM steps)", f"{name} (largest sample difference {diff:.1e})"
                  if name == "eps_pairs" else name, f"{compile_s[name]:.1f}", f"{best[name]:.3f}"] for name in calls]
    return rows


def normal_rows(rounds: int, shape=(2, 12, 8, 16, 16, 4)) -> list[list[str]]:
    """``jax.random.normal`` of an N-d shape against ``rng.normal`` (flat, reshaped): compile and run."""
    from a2a_jax import rng

    key, calls, compile_s, draws = jax.random.key(0), {}, {}, {}
    for name, draw in (("jax.random.normal", jax.random.normal), ("rng.normal (flat, reshaped)", rng.normal)):
        fn = jax.jit(lambda k, draw=draw: draw(k, shape))
        t0 = time.perf_counter()
        draws[name] = jax.block_until_ready(fn(key))
        compile_s[name] = time.perf_counter() - t0
        calls[name] = lambda fn=fn: fn(key)
    same = all(bool((d == draws["jax.random.normal"]).all()) for d in draws.values())
    best = fastest_rounds(calls, rounds)
    return [[f"normal draw {shape}", f"{name}{' (same values)' if same and i else ''}", f"{compile_s[name]:.1f}",
             f"{best[name]:.4f}"] for i, name in enumerate(calls)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5, help="timed rounds (each variant once a round; the fastest counts)")
    ap.add_argument("--tiny", action="store_true", help="tiny models (a smoke run)")
    args = ap.parse_args()
    small = load_config(IndomainTrainConfig, "indomain_tiny" if args.tiny else "indomain_miniature")
    prior_cfg = PriorConfig(model=small.model, text_len=4) if args.tiny else PriorConfig()
    prior_train = dataclasses.replace(indomain_train_config(PriorTrainConfig(prior=prior_cfg)), batch_size=4)
    rows = normal_rows(args.rounds)
    rows += train_step_rows("in-domain model", small, args.rounds)
    rows += train_step_rows("prior", prior_train, args.rounds)
    rows += plan_rows(small, prior_cfg, args.rounds)
    print(f"device: {jax.devices()[0].device_kind}, XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}, jax {jax.__version__}")
    print(markdown_table([["program", "variant", "compile s", "run s (fastest round)"], *rows]))


if __name__ == "__main__":
    main()
