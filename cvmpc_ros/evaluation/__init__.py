"""Experiment harness: episodes in the lockstep simulator and the paper's metrics."""
