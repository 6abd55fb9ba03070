"""Thin console-script mains: ``rsac-train``, ``rsac-eval``, ``rsac-plan``, ``rsac-expert``, ``rsac-report``,
``rsac-export``."""
