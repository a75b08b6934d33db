# visnav train --algo ddpg: SB3 DDPG baseline, continuous action mode (paper: buffer 1e6, tau 0.001, batch 64; buffer 1e5 here, see docs/training.md).
# Every key is optional; an unknown key is an error. Generated from the config dataclass defaults.

# Gymnasium ID (``VisNav-*-v0``, ``CartPole-v1``, ...) or ``module:EnvId`` (the module is imported first).
env_id: VisNav-Straight-v0
# Keyword arguments for ``gymnasium.make`` / ``make_vec`` (e.g. ``{width: 32, height: 32}``).
env_kwargs: {action_mode: continuous}
# Environment steps to train for (summed over the parallel envs).
total_steps: 1000000
# Seeds torch, NumPy, Python's ``random`` and the training envs (env i gets ``seed + i``).
seed: 0
# Parallel envs (each SB3 step collects one transition per env).
num_envs: 4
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
# Adam learning rate (actor and critic).
learning_rate: 0.0001
# Discount factor (paper: 0.99).
gamma: 0.99
# Minibatch size (paper: 64 for every algorithm).
batch_size: 64
# Hidden widths of the policy/value (or Q) heads on the shared features (the paper's 256 → 128).
net_arch: [256, 128]
# Replay transitions (paper: 10⁶; see the module docstring for the memory).
buffer_size: 100000
# Env steps of random actions before learning.
learning_starts: 1000
# Target-network Polyak coefficient (paper: 0.001).
tau: 0.001
# Env steps (per env) between updates.
train_freq: 4
# Gradient steps per update.
gradient_steps: 1
# σ of the Gaussian exploration noise on the normalised actions.
action_noise: 0.1
