"""What a diagram with a DRL agent needs to run: the ``controllers.DRLAgent`` and
``controllers.Reward`` blocks (:mod:`.agent`, registered through the ``blocksim.blocks`` entry
point), the reward weights (:mod:`.reward`) and the policy file with its in-loop MLP
(:mod:`.policy`). Nothing here imports torch."""
