# PPO attacker, default training run (baselines.attackers.ppo.TrainingConfig).
plan: configs/plans/thesis_4_5_1_admm_unsecured.json   # the plan attacked (digest is recorded)
timesteps: 500000       # environment steps in total (all envs together)
n_envs: 64              # episodes stepped together in one batched core
seed: 0
net_arch: [64, 64]      # MLP of policy and value function
learning_rate: 0.0003
n_steps: 64             # rollout length per env between updates (64 x 64 = 4096 steps)
batch_size: 1024
n_epochs: 5
gamma: 0.99
ent_coef: 0.0
attacker_shaping: 0.03  # -shaping x distance to the nearest forbidden region, per step
check_filter: chain     # actions keep every later check passable (baselines.attackers.chain_filter);
                        # true / next: only the next check (check_filter.py); false: raw commands
action_prior: aim       # actions are offsets from the greedy attack (drive at the nearest forbidden
                        # point, engaged); none: raw velocity and engage
validation_episodes: 200  # keep the checkpoint with the best undetected rate on these episodes
checkpoint_every: 50000 # steps between checkpoints (for --resume)
torch_threads: 1        # faster than more threads for networks this small on small machines
