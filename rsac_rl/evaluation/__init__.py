"""Evaluation: one batched rollout loop, path metrics (optimality ratio, SPL), ``eval.json``, and loading
any saved policy without training code."""
