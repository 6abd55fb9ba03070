"""Thin console-script mains: ``rsac-train``, ``rsac-eval``, ``rsac-plan``, ``rsac-expert``, ``rsac-report``,
``rsac-export``.

TorchRL logs INFO lines (``Initialized LazyTensorStorage ...``) in colour on stdout when it is imported; the
console scripts keep its level at WARNING unless the user set ``RL_LOGGING_LEVEL`` (read at TorchRL's import).
"""

import os

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")
