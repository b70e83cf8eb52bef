"""Research probes: one-off diagnostics of the DRL training and of the CRH5 models, each run from
the repository root as ``python -m scripts.probes.NAME --help``. Their findings are recorded in
``docs/notes/``; nothing in the product imports them.

``scan_warm_start``, ``rate_split`` and ``power_split`` run variants of the dual rectifier's
diagram with ``blocksim compare``'s metrics; ``pwm_edge_accuracy`` measures the switching model's
edge placement; ``critic_gradient_check``, ``actor_step_check`` and ``td_target_slope`` examine a
training run's critic and actor (``run_dir`` holds what these share).
"""
