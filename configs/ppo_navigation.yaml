# SB3 PPO at the pretrained recipe's step budget, same env and observation (the issue-7 comparison):
#   visnav train --algo ppo --config configs/ppo_navigation.yaml --seed 1 --out runs/ppo_nav_s1
env_id: VisNav-Suite-v0
env_kwargs: {split: train, observation_keys: [rgb, depth, state, route]}
encoder: paper_cnn
total_steps: 500000
num_envs: 16
seed: 1
eval_every: 100000
eval_episodes: 200
checkpoint_every: 20000
