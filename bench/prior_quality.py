"""The stand-in prior's own quality, per task, in its own domain and in a held-out camera view
(a2a_jax.eval.prior_domain): continued-denoising error on held-out corpus episodes against no
motion, its wrong-caption self and the codec floor, and the acceptance verdict of a shipped
prior. Collects the two held-out datasets under --out (resumed) and prints the tables.

    python bench/prior_quality.py [--prior a2a_jax/assets/prior] [--corpus collect_corpus_web] \\
        [--out outputs/prior_domain] [--episodes 3] [--clips 12] [--tasks door-close reach ...]
"""

from __future__ import annotations

import argparse
import pathlib

import jax

import a2a_jax
from a2a_jax.eval.prior_domain import PriorDomainConfig, prior_domain_report
from a2a_jax.train.prior import DEFAULT_PRIOR, load_prior


def main() -> None:
    a2a_jax.setup()  # XLA flags, compile cache, MUJOCO_GL: before JAX's first computation
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--prior", default=str(DEFAULT_PRIOR))
    parser.add_argument("--corpus", default=PriorDomainConfig.corpus,
                        help="the prior's corpus config (the shipped prior's: collect_corpus_web; collect_corpus for one "
                             "trained on the one-camera corpus)")
    parser.add_argument("--out", default="outputs/prior_domain", help="folder of the held-out datasets")
    parser.add_argument("--episodes", type=int, default=PriorDomainConfig.episodes, help="held-out episodes per task")
    parser.add_argument("--clips", type=int, default=12, help="clips per task")
    parser.add_argument("--tasks", nargs="*", default=[], help="tasks (default: the paper's 14)")
    args = parser.parse_args()
    cfg = PriorDomainConfig(corpus=args.corpus, tasks=tuple(args.tasks), episodes=args.episodes, clips=args.clips)
    text = prior_domain_report(cfg, args.prior, load_prior(args.prior), pathlib.Path(args.out))
    print(f"device: {jax.devices()[0].device_kind}; prior {args.prior}\n\n{text}")


if __name__ == "__main__":
    main()
