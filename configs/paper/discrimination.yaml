# Paper appendix "Policy Discrimination": a2a discriminate config=paper/discrimination reward.composition.mode=<mode>
# Policy discrimination (paper appendix): grid over context window, stride, noise level.
# The model: reward.composition.mode + reward.indomain_dir / reward.large (see configs/tdmpc_metaworld.yaml).
reward:
  composition: {mode: ipa}
  tadpole: {noise_level: 700, windows_per_call: 4}
context_windows: [4, 8, 16]
strides: [1, 2, 4, 8]
out: outputs/paper/discrimination.md
