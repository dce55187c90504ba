"""Evaluation: video-quality metrics (I3D features, FVD) and the generation they judge."""
