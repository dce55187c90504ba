"""DeepMind Control humanoid and dog in MJX (``make_env("dmc-humanoid-walk")``)."""
