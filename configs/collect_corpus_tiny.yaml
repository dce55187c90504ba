# a2a collect: the prior's corpus (configs/collect_corpus.yaml) at test size: one task of the paper's
# table and one of the caption table only, 2 episodes of at most 12 steps. tests/test_prior.py uses it.
base: collect_corpus
out: outputs/corpus_tiny
tasks: [drawer-open, push]
policies:
  - {name: expert, p_expert: 1.0, episodes: 2}
batch_size: 2
max_steps: 12
