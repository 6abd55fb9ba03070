"""Evaluation: one batched rollout loop (:mod:`.rollout`), path metrics (optimality ratio, SPL:
:mod:`.metrics`), ``evaluate`` -> ``eval.json`` (:mod:`.evaluate`), loading any saved policy without
training code (:mod:`.checkpoint`) and the path figures it writes (``plots/path_*.png``: :mod:`.figures`, with
:mod:`.field_drawing` and :mod:`.outcomes`). Never imports training, algorithm or analysis code."""
