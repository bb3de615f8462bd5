"""Vehicle simulators that make drives with ground truth (not used by the daemon)."""
