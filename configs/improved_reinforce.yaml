# visnav train --algo improved-reinforce: improved REINFORCE (the paper's method, Hu 2026 §3.1), paper hyperparameters as defaults.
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
# Adam learning rate for actor and critic (paper: 5e-5).
learning_rate: 5.0e-05
# Decay the learning rate linearly to 0 over ``total_steps`` (not in the paper; steadies short runs).
anneal_lr: false
# Adam epsilon.
adam_eps: 1.0e-05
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
# Standardise advantages per batch (not in the paper).
normalize_advantage: false
# Bound the critic output to ``[lo, hi]`` (the paper's [0, 100]); ``None`` = unbounded.
value_bounds: null
# Keep conv weights in channels-last memory format (about 1.5× faster forward + backward on CPU).
channels_last: true
# Env steps at the start in which the classical planner labels every state and the actor imitates it instead of
# following the policy gradient (DAgger-style warm start; not in the paper; 0 = the paper's pure RL). Needs a
# visnav env, native vectorization.
imitation_steps: 0
# Weight of the cross-entropy to the planner's targets during the imitation phase.
imitation_coef: 1.0
# Imitation targets: 0 = the planner's action (one-hot); > 0 = softmax of minus the planner's cost of each first
# action over this temperature (cost units: a near-tie is ~0.05, a predicted collision ~1000), which spreads
# near-ties and tells the actor which actions are fatal.
imitation_temperature: 0.0
# With soft targets, the share of each imitation target put on the action the planner chose: ``(1 −
# w)·softmax(costs) + w·one-hot(choice)``. Where the first-action costs nearly tie (straight against a slight
# turn), the soft target splits evenly and the learner's arg-max keeps driving straight while the planner, held
# by its hysteresis, drifts aside for many decisions in a row; the choice breaks such ties its way. 0 = soft
# targets only.
imitation_choice_weight: 0.0
# Weight of an unlikelihood term ``−log(1 − π(fatal))`` beside every imitation cross-entropy, where the fatal
# actions of a state are those the planner costs more than ``imitation_fatal_margin`` above its cheapest (a
# predicted collision or trap): the cross-entropy alone leaves real mass on a fatal action wherever it is near-
# tied in the actor's eyes with the one safe action; 0 = none (see
# :func:`visnav.algos.imitation.imitation_loss`).
imitation_fatal_coef: 0.0
# Cost above the cheapest action's that marks an action fatal for ``imitation_fatal_coef`` (cost units: a trap
# ~300, a predicted collision ~1000, near-ties below 1).
imitation_fatal_margin: 250.0
# Weight the imitation cross-entropy of each state by ``1 + w·(max target − 1/A)/(1 − 1/A)`` (1 for a uniform
# target, 1 + w for a one-hot one), so the states where the planner is sure of one action count more than the
# near-ties of an open road (:func:`visnav.algos.imitation.imitation_loss`); 0 = a plain mean.
imitation_sharp_weight: 0.0
# What the actor learns from the planner's costs: ``cross_entropy`` to the soft targets (their mean over the
# states the camera cannot tell apart, whose arg-max is the action most often near the best) or
# ``cost_regression``, the logits regress ``−log1p((c − min c)/T)`` with a squared loss (their mean, so the arg-
# max is the action of least expected cost; :func:`visnav.algos.imitation.imitation_loss`). Needs
# ``imitation_temperature`` > 0; ``imitation_sharp_weight`` and ``imitation_choice_weight`` do not apply.
imitation_objective: cross_entropy
# Label with the planner without its hysteresis (no switch cost, no warm-started plan), so a label is a function
# of the current state alone; False = the planner exactly as it drives.
imitation_memoryless: false
# Decision steps the labelling planner holds the first action of each candidate before its continuation (its
# ``first_steps``; 2 = the planner as it drives). Longer holds price an action by what happens when the learner
# keeps it for a while: a swerve the learner starts late, or an action that stays safe only if an exact
# correction follows at once, then costs more.
imitation_first_hold: 2
# Overrides of the labelling planner's local-search settings, by their names in
# :class:`visnav.algos.planner.LocalPlannerConfig` (e.g. ``{steer_cost: 0.0}``); the planner baseline is not
# affected; empty = the planner as it drives. Check a teacher on its own first (``visnav evaluate --planner
# --planner-set KEY=VALUE``): its tuning is tight, e.g. ``soft_dynamic: 1.6`` (more clearance to agents) makes
# the planner itself time out in 12 % of the sim test instances.
imitation_planner: {}
# > 0: this many learner decisions after each labelled state, the cost of the action the learner took there is
# replaced, in the replay buffer, by the planner's cost of the learner's actual next decisions followed by the
# planner's best continuation, and the state's target is rebuilt (AggreVaTe-style: the learner's choice priced
# by the learner's own continuation, see :class:`visnav.algos.imitation.HindsightRelabeller`); needs the replay
# buffer; 0 = off.
imitation_hindsight_steps: 0
# DAgger β at the start: probability that the planner's action is executed instead of the policy's; falls
# linearly to 0 over the imitation phase.
expert_mix_start: 0.5
# Replace each replayed state's target, ``k`` decisions after it was labelled, by the mean of its own and the
# next ``k`` targets along the learner's path in the same episode, so mass moves onto a swerve the planner will
# need shortly (:class:`visnav.algos.imitation.LookaheadTargets`); 0 = each state keeps its own target. Needs
# the replay buffer; not combinable with ``imitation_hindsight_steps``.
imitation_lookahead: 0
# During the warm start the learner drives a sample of ``softmax(logits / T)`` (ε-greedy still applies): 1 = its
# own softmax, as the policy-gradient update needs; 0 = its arg-max, so the labelled states are those of the
# greedy policy that is evaluated and shipped; in between, samples closer to the greedy path (the warm start
# imitates, so the executed action only decides which states get labelled).
imitation_rollout_temperature: 1.0
# During the warm start, where the planner's cost of the action about to be executed exceeds the cheapest
# action's by more than this (cost units: a trap ~300, a predicted collision ~1000), the planner's action is
# executed instead — an expert intervention as in HG-DAgger (Kelly et al. 2019), which keeps the learner's
# episodes out of collisions and traps while it drives; 0 = off (β-mixing only).
takeover_margin: 0.0
# Labelled states kept for replay during the imitation phase (uint8 images: ~16 KiB each at 64×64).
imitation_buffer: 100000
# States per replayed imitation minibatch.
imitation_batch_size: 256
# Replayed imitation minibatch updates after each rollout update (0 = imitate the rollout only).
imitation_updates: 1
# Strength of the photometric jitter (brightness, contrast, colour balance) of the ``rgb`` image in replayed
# imitation minibatches, so the actor does not learn obstacles by their colour under the training light (the
# test split's lighting combinations are new); 0 = none. See :class:`visnav.algos.imitation.PhotometricJitter`.
imitation_augment: 0.0
# Probability that a replayed imitation state's ``rgb`` image is replaced by flat grey, so the actor must also
# drive from depth alone; 0 = never.
imitation_rgb_dropout: 0.0
# After the warm start, the weight of a replayed imitation term (one minibatch of the warm start's labelled
# states) added to each policy-gradient update, which keeps the fine-tuned actor near the planner (DAPG-style,
# Rajeswaran et al. 2018); 0 = the paper's update alone.
finetune_imitation_coef: 0.0
# How the trained policy drives in every evaluation of the run and in ``visnav evaluate`` of its checkpoints:
# ``argmax`` (greedy: the most probable action) or ``interpolation`` (the paper's action interpolation: the
# probability-weighted mean of the 6 actions' wheel commands, smoothed; VisNav envs only, see
# :mod:`visnav.envs.decision`). Training itself samples discrete actions either way.
decision_rule: argmax
# With ``decision_rule: interpolation``: weight of the previous wheel command in the exponential smoothing of
# the interpolated commands (0 = none, must be below 1).
interpolation_smoothing: 0.0
