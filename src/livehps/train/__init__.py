"""Training: window datasets, the paper's losses, the staged loop with checkpoints and DDP."""
