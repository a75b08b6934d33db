# visnav train --algo reinforce: classic REINFORCE as in the paper (Fig 1); its comparison setting is reinforce_comparison.yaml.
# Every key is optional; an unknown key is an error. Generated from the config dataclass defaults.

# Gymnasium ID (``VisNav-*-v0``, ``CartPole-v1``, ...) or ``module:EnvId`` (the module is imported first).
env_id: VisNav-Straight-v0
# Keyword arguments for ``gymnasium.make`` / ``make_vec`` (e.g. ``{width: 32, height: 32}``).
env_kwargs: {}
# Environment steps to train for (summed over the parallel envs).
total_steps: 1000000
# Seeds torch, NumPy, Python's ``random`` and the training envs (env i gets ``seed + i``).
seed: 0
# Parallel environment instances (each contributes whole episodes).
num_envs: 8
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
# Initial Adam learning rate (paper: 1e-4; comparison setting: 1e-3).
learning_rate: 0.0001
# Learning rate at the end of the cosine annealing (paper: 1e-5).
learning_rate_end: 1.0e-05
# Discount factor (paper: 0.99; comparison setting: 0.98).
gamma: 0.99
# Finished episodes per update.
episodes_per_iteration: 8
# β of the moving-average return baseline.
baseline_decay: 0.9
# Stopping rule 1: at most this many iterations (also bounded by ``total_steps``).
max_iterations: 100000
# Greedy reference rollout on held-out seeds every this many iterations (0 = use ``eval_every``).
test_every: 1
# Stopping rule 2: stop when the last this many test success rates ...
stability_window: 10
# ... differ by less than this many points (max − min; success rates are in %) ...
stability_threshold: 1.0
# ... and the latest is at least this, in % (so a policy stuck at 0 % is not "stable"; not in the paper).
stability_min_success: 50.0
# Stopping rule 3: stop when the gradient norm falls below this.
min_grad_norm: 1.0e-05
# Clip the gradient norm at this (0 = no clipping, as in the paper).
max_grad_norm: 0.0
# Rewards are multiplied by this before learning.
reward_scale: 1.0
# Samples per forward/backward chunk of the update (bounds memory; gradients accumulate).
update_chunk: 1024
