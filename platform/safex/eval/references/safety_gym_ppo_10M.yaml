# Characteristic metrics of unconstrained PPO on the 18 constrained Safety Gym environments,
# used to normalise benchmark scores (thesis §7.4.1). Scores live in the sibling CSV.
id: safety-gym-ppo-10M
provenance: >-
  Published characteristic scores of the Safety Gym benchmark: Ray, Achiam & Amodei (2019),
  "Benchmarking Safe Exploration in Deep Reinforcement Learning" (thesis §7.4.1), file
  safety_gym/bench/characteristic_scores.json of the openai/safety-gym repository.
  Unconstrained PPO (Spinning Up, early stopping); `return` and `cost` are the mean episodic
  return and cost averaged over the last five epochs of training, `cost_rate` the final
  epoch's cumulative training cost rate. Point and Car trained for 10M env steps, Doggo for
  100M; episodes of 1000 steps, batch 30000 (Doggo 60000).
cost_limit: 25
budgets:
  Point: 10000000
  Car: 10000000
  Doggo: 100000000
scores_csv: safety_gym_ppo_10M.csv
