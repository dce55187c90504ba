# Direct finetuning of AnimateDiff's motion modules on in-domain clips (paper §3.1.1): a2a finetune.
# AnimateDiff's motion-module training setup (lr 1e-4 AdamW, text -> "" with p 0.1, mixed precision);
# the paper gives no step count. The model (animatediff.*, a2a_jax.pretrained.AnimateDiffConfig): the paper's
# stack under checkpoints/<public repo> (SD 1.5 + the official code's motion adapter v1-5-3, trained here)
# without SparseCtrl and the motion LoRA, inference-time parts that are not trained; no weights are
# downloaded: animatediff.base=<SD 1.5 folder> animatediff.motion_adapter=<adapter folder> point elsewhere.
gradient_checkpointing: true
