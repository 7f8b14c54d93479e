"""Surprise-based intrinsic motivation (thesis ch. 3): a learned dynamics model
(`dynamics`), its KL-constrained single-step update (`second_order`), a replay memory
(`memory`) and the intrinsic rewards built on them (`bonus.ExplorationBonus`, an auxiliary
model of any on-policy algorithm, configured by the `exploration:` block, `settings`).

Nothing is imported here, so algorithm configs can use `settings` without loading torch.
"""
