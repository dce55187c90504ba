# The miniature benchmark's inverse dynamics model (a2a quickstart): idm_tiny's 64 px conv encoder
# with early fusion (the frame pair and its difference as 9 input channels), trained on frame
# pairs up to 8 steps apart (target: the mean action over the gap), since the in-domain model's
# plans spread their 8 frames over the rest of the episode (AVDC's clips). On the CPU size
# (in-domain only, 4 rollouts each of door-close*, reach*, drawer-close) consecutive pairs gave
# 0, 0, 1 successes; gaps up to 8 gave 3, 0, 4 (docs/miniature.md).
base: idm_tiny
model:
  fusion: early
data:
  max_gap: 8
out_dir: runs/idm_miniature
