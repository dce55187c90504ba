"""Sharding over devices (a2a_jax.parallel) on 4 fake CPU devices: data-parallel training equals
single-device training, and the state really lives on every device. Fake devices need
``XLA_FLAGS`` before JAX starts, so the multi-device checks run in a fresh interpreter."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from a2a_jax.parallel import check_divisible, device_mesh, shard_batch

FOUR_DEVICES = textwrap.dedent(
    """
    import json, sys
    import a2a_jax, jax, numpy as np
    from a2a_jax.config import load_config
    from a2a_jax.parallel import device_mesh, shard_batch
    from a2a_jax.train.indomain import IndomainTrainConfig, synthetic_clips, train

    assert len(jax.devices()) == 4, jax.devices()
    out = {}
    base = ["sample_every=0", "log_every=1000", "steps=3", "ckpt_every=3", "batch_size=8"]
    for devices in (1, 4):
        cfg = load_config(IndomainTrainConfig, "indomain_tiny", base + [f"devices={devices}", f"out_dir={sys.argv[1]}/d{devices}"])
        data = synthetic_clips(8, cfg.model.frames, cfg.model.latent_size, 4, cfg.model.text_dim)
        result = train(cfg, data)
        leaf = jax.tree.leaves(result.state.params)[0]
        out[devices] = {"losses": result.losses, "n_devices": len(leaf.sharding.device_set),
                        "params": float(sum(np.abs(np.asarray(p)).sum() for p in jax.tree.leaves(result.state.params)))}
    mesh = device_mesh()
    x = shard_batch(np.arange(8.0).reshape(8, 1), mesh)
    out["shards"] = [s.data.shape[0] for s in x.addressable_shards]
    try:
        shard_batch(np.zeros((6, 1)), mesh)
    except ValueError as e:
        out["indivisible"] = str(e)
    print("RESULT" + json.dumps(out))
    """
)


def test_data_parallel_training_on_four_devices_equals_one_device(tmp_path):
    env = {**os.environ, "XLA_FLAGS": os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"}
    proc = subprocess.run([sys.executable, "-c", FOUR_DEVICES, str(tmp_path)], env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    import json

    out = json.loads(proc.stdout.split("RESULT", 1)[1])
    one, four = out["1"], out["4"]
    assert one["n_devices"] == 1 and four["n_devices"] == 4
    np.testing.assert_allclose(four["losses"], one["losses"], rtol=1e-4)
    np.testing.assert_allclose(four["params"], one["params"], rtol=1e-5)
    assert out["shards"] == [2, 2, 2, 2]
    assert out["indivisible"] == "batch of 6 does not split over 4 devices; use a multiple of 4"


def test_bad_device_counts_and_batches_are_named():
    with pytest.raises(ValueError, match="devices=99"):
        device_mesh(99)
    mesh = device_mesh(1)
    check_divisible(5, mesh)  # one device takes any batch
    with pytest.raises(ValueError, match=r"sizes \[2, 3\]"):
        shard_batch({"a": np.zeros((2, 1)), "b": np.zeros((3, 1))}, mesh)
