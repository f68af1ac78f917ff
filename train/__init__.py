"""Training: networks, masked distributions, imitation and RL losses, the jitted loops, checkpoints, logs."""
