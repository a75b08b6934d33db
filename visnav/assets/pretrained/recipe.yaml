# The recipe of the shipped pretrained policy (visnav/assets/pretrained, see its MODEL_CARD.md). It ships
# inside the package (visnav.pretrained.recipe_path()); configs/pretrained.yaml in the repository is a link
# to this file:
#   visnav train --algo improved-reinforce --config configs/pretrained.yaml --seed 1 --out runs/pretrained_s1
# improved-reinforce on the scenario suite's training split (800 instances, out of distribution to the test
# split): a planner-labelled DAgger warm start (imitation_*: the learner drives, the planner labels soft
# targets, replayed states get photometric jitter), then the paper's actor-critic update with an imitation
# anchor. Deviations from the paper are listed in docs/training.md.
env_id: VisNav-Suite-v0
# 64x64 RGB-D + state, plus the route look-ahead points (visnav.envs.route)
env_kwargs: {split: train, observation_keys: [rgb, depth, state, route]}
encoder: paper_cnn
total_steps: 500000
num_envs: 16
seed: 1
learning_rate: 5.0e-4
anneal_lr: true
reward_scale: 0.01
imitation_steps: 450000
# soft targets: softmax of minus the planner's per-action costs at temperature 0.15 (cost units)
imitation_temperature: 0.15
imitation_updates: 4
imitation_batch_size: 128
imitation_buffer: 100000
imitation_anchor_coef: 1.0
# photometric jitter of every replayed imitation minibatch: brightness exp(U(-0.6, 0.6)), contrast and
# colour balance per sample, and 15 % of its colour images replaced by flat grey (RAD-style augmentation)
imitation_augment: 0.6
imitation_rgb_dropout: 0.15
# greedy evaluation on all 200 test-split scenarios (eval/success_rate = NSR, in %; eval/train_wall_s)
eval_every: 100000
eval_episodes: 200
checkpoint_every: 20000
