"""``python -m a2a_jax.cli VERB ...``: the ``a2a`` command (where the console script is not on PATH)."""

import sys

from a2a_jax.cli import main

sys.exit(main())
