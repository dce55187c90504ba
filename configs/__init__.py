"""The shipped configs (YAML): kept at the top level of the repository, installed as the package
data of ``a2a_jax.configs``."""
