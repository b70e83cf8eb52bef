"""Training a DRL agent block (needs the ``learn`` extra: torch, gymnasium): TD3 (:mod:`.td3`),
the prioritized replay (:mod:`.replay`), the trainer behind ``blocksim train`` (:mod:`.train`),
a Gymnasium environment over any diagram (:mod:`.env`) and the policy's torch conversion
(:mod:`.torch_policy`)."""
