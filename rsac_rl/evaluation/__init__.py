"""Evaluation: one batched rollout loop (:mod:`.rollout`), path metrics (optimality ratio, SPL:
:mod:`.metrics`), ``evaluate`` -> ``eval.json`` (:mod:`.evaluate`), and loading any saved policy without
training code (:mod:`.checkpoint`). Never imports training or algorithm code."""
