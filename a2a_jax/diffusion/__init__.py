"""Diffusion core: noise schedules, ε- or v-prediction loss, DDIM/DDPM/LCM sampling with classifier-free guidance."""

from a2a_jax.diffusion.loss import diffusion_loss
from a2a_jax.diffusion.sampling import (
    SamplerConfig,
    add_noise,
    classifier_free_guidance,
    continued_denoising,
    ddim_loop,
    ddim_sample,
    ddim_step,
    ddim_timesteps,
    ddpm_step,
    lcm_boundary_scalings,
    lcm_sample,
    lcm_step,
    lcm_timesteps,
    predict_x0,
    sample,
)
from a2a_jax.diffusion.schedule import (
    NoiseSchedule,
    ScheduleConfig,
    assert_same_schedule,
    make_schedule,
    schedule_from_config,
)

__all__ = [
    "NoiseSchedule",
    "SamplerConfig",
    "ScheduleConfig",
    "add_noise",
    "assert_same_schedule",
    "classifier_free_guidance",
    "continued_denoising",
    "ddim_loop",
    "ddim_sample",
    "ddim_step",
    "ddim_timesteps",
    "ddpm_step",
    "diffusion_loss",
    "lcm_boundary_scalings",
    "lcm_sample",
    "lcm_step",
    "lcm_timesteps",
    "make_schedule",
    "predict_x0",
    "sample",
    "schedule_from_config",
]
