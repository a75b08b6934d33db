# visnav train --algo improved-reinforce: improved REINFORCE (the paper's method, Hu 2026 §3.1), paper hyperparameters as defaults; the planner-labelled warm start (imitation_*) is off unless imitation_steps > 0.
# Every key is optional; an unknown key is an error. Generated from the config dataclass defaults.

# Gymnasium ID (``VisNav-*-v0``, ``CartPole-v1``, ...) or ``module:EnvId`` (the module is imported first).
env_id: VisNav-Straight-v0
# Keyword arguments for ``gymnasium.make`` / ``make_vec`` (e.g. ``{width: 32, height: 32}``).
env_kwargs: {}
# Environment steps to train for (summed over the parallel envs).
total_steps: 1000000
# Seeds torch, NumPy, Python's ``random`` and the training envs (env i gets ``seed + i``).
seed: 0
# Parallel environment instances.
num_envs: 16
# ``auto`` (the env's native batched vector env when it autoresets on the same step, else ``sync``), ``native``,
# ``sync`` (in-process loop) or ``async`` (one subprocess per env, for heavy third-party envs).
vectorization: auto
# Image encoder (``paper_cnn``, ``res_attn``, ``res_attn_lite``, ``transformer``); vector observations always
# use the MLP encoder.
encoder: paper_cnn
# Observation keys fed to the image encoder (``obs`` for an env whose observation is a bare Box); every other
# key is flattened into the vector beside it. ``null``: a 3-D Box (or a 2-D uint8 Box) with both sides of at
# least 8 pixels is an image, anything else (1-D, float 2-D tables, small grids) a vector; ``[]`` feeds
# everything to the MLP encoder.
image_keys: null
# ``torch.set_num_threads``. 1 by default: on the 2-core reference machine, 2 threads are ~1.3× faster when the
# machine is otherwise idle but up to 50× slower when another process competes for the cores (OpenMP threads
# spin-waiting on a descheduled peer); 1 thread never falls off that cliff.
torch_threads: 1
# Greedy evaluation on held-out seeds every this many env steps (0 = only at the end).
eval_every: 50000
# Episodes per evaluation (run in parallel, one episode per instance, so short failures do not bias it).
eval_episodes: 16
# First seed of the evaluation envs; training envs use ``seed ...seed + num_envs - 1`` and draw every further
# episode from those streams, so evaluation scenes are held out.
eval_seed: 1000000
# Extra kwargs for the evaluation env (``VisNav-Suite-v0`` evaluates on ``split: test`` unless set here).
eval_env_kwargs: {}
# Checkpoint every this many env steps (and always at the end).
checkpoint_every: 100000
# Keep the newest this many checkpoints (older ones are deleted).
keep_checkpoints: 3
# Write ``charts/SPS`` and the latest losses every this many env steps.
log_every: 2000
# Show a tqdm progress bar.
progress: true
# Env steps at the start during which the planner labels every visited state and the actor imitates it instead
# of following the policy gradient; 0 = off (the paper's pure actor-critic). Needs a visnav env with native
# vectorization.
imitation_steps: 0
# Temperature of the soft targets ``softmax(−(c − min c) / T)`` over the planner's per-action costs (cost units:
# a near-tie is ~0.05, a predicted collision ~1000).
imitation_temperature: 0.15
# Replayed imitation minibatch updates after each rollout update during the warm start (0 = imitate the rollout
# only).
imitation_updates: 4
# States per replayed minibatch.
imitation_batch_size: 128
# Labelled states kept for replay (uint8 images: ~16 KiB each at 64×64 RGB-D).
imitation_buffer: 100000
# Strength ``s`` of the photometric jitter of every replayed ``rgb`` image: brightness ``exp(U(−s, s))``,
# contrast ``exp(U(−s/2, s/2))`` and per-channel gain ``exp(U(−s/3, s/3))``, per sample; 0 = none.
imitation_augment: 0.6
# Probability that a replayed state's ``rgb`` image is replaced by flat grey, so the actor also learns to drive
# from depth alone; 0 = never.
imitation_rgb_dropout: 0.15
# After the warm start, weight of the cross-entropy on one replayed minibatch added to every policy-gradient
# update (keeps the fine-tuned actor near what it imitated); 0 = the paper's update alone.
imitation_anchor_coef: 1.0
# Adam learning rate for actor and critic (paper: 5e-5).
learning_rate: 5.0e-05
# Decay the learning rate linearly to 0 over ``total_steps`` (not in the paper; steadies short runs).
anneal_lr: false
# Discount factor (paper: 0.99).
gamma: 0.99
# Steps per env between updates; 1 = the paper's single-step TD update, 5 = short n-step returns (more stable
# targets and 5× fewer optimizer steps for the same data).
n_steps: 5
# λ of the advantage: 1 = plain n-step TD error, 0 = one-step TD error at every step of the window.
gae_lambda: 1.0
# ε at the start: probability of a uniformly random action instead of a softmax sample.
epsilon_start: 0.1
# ε after the schedule.
epsilon_end: 0.01
# Fraction of ``total_steps`` over which ε falls linearly from start to end.
epsilon_fraction: 0.5
# Entropy bonus coefficient (the paper's "regularisation" of the actor output; 0 = none).
ent_coef: 0.01
# Weight of the critic's squared TD error in the shared loss.
vf_coef: 0.5
# Gradient clipping threshold (paper: 10).
max_grad_norm: 10.0
# Rewards are multiplied by this before learning (1 = the paper's raw rewards).
reward_scale: 1.0
# Bound the critic output to ``[lo, hi]`` (the paper's [0, 100]); ``None`` = unbounded.
value_bounds: null
# How the trained policy drives in every evaluation of the run and in ``visnav evaluate`` of its checkpoints:
# ``argmax`` (greedy: the most probable action) or ``interpolation`` (the paper's action interpolation: the
# probability-weighted mean of the 6 actions' wheel commands, smoothed; VisNav envs only, see
# :mod:`visnav.envs.decision`). Training itself samples discrete actions either way.
decision_rule: argmax
# With ``decision_rule: interpolation``: weight of the previous wheel command in the exponential smoothing of
# the interpolated commands (0 = none, must be below 1).
interpolation_smoothing: 0.0
# Rollout workers: Ray actors of one CPU each that step the ``num_envs`` instances between them (with their own
# planner labels in the warm start); 0 = everything in this process, and Ray is not imported.
workers: 0
# With ``workers``: ``sync`` (each update waits for every worker's gradient on its share of the batch: the
# update of the whole batch, reproducible for a seed) or ``async`` (the paper's asynchronous parallel updates:
# workers keep collecting with the weights they were last sent, the learner trains on each rollout as it comes,
# and V-trace corrects for the older weights that acted).
worker_mode: sync
# With ``workers``: the Ray cluster to run them on (``HOST:PORT``, as ``ray start --head`` prints it); ``null``
# = a Ray instance of this run on this machine, on 127.0.0.1, stopped when the run ends.
ray_address: null
