"""Controllers beyond the block library: :mod:`controllers.runtime` (the DRL agent and reward
blocks and the policy file: what a diagram needs to run, no torch) and
:mod:`controllers.learning` (TD3, the prioritized replay, the trainer behind ``blocksim train``
and the Gymnasium environment: needs the ``learn`` extra). The classical PI loops are YAML
subsystems in ``diagrams/lib/``."""
