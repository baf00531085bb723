# One predicted line of a LanePerception, sampled on the parent's x grid.
# Lateral offset per point, m, +left.
float32[] y
# Data (aleatoric) standard deviation per point, m.
float32[] std
# Line probability, 0..1 (the path: 1).
float32 prob
# Optional on-board model (epistemic, e.g. MC-dropout) standard deviation per point, m; empty if absent.
float32[] model_std
