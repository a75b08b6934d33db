"""The numbers Hu (2026) reports, with the table or figure each comes from.

Source: Hu (2026), PLoS One 21(5): e0347775 (text in ``shared/paper/``). The paper's tables are
given in its text as numbers, not always as full tables; where it states only a difference or a
range, that is what is recorded here (``derived`` marks values computed from stated differences).
Paper results come from CARLA (Town05) and a real robot, ours from the embedded simulator: they
are cited beside ours, never mixed into our statistics. Percentages are in percent, times in seconds
unless the key says otherwise.
"""

from __future__ import annotations

from typing import Any

# Table 2: navigation success rate (simulation, real scene), path deviation rate, navigation stability (%).
TABLE2: dict[str, dict[str, float]] = {
    "improved_reinforce": {"nsr_sim": 92.5, "nsr_real": 92.3, "path_deviation_rate": 2.1, "stability": 93.5},
    "reinforce": {"nsr_sim": 90.1, "nsr_real": 90.5, "path_deviation_rate": 3.1, "stability": 86.1},
    "ddpg": {"nsr_sim": 81.7, "nsr_real": 81.2, "path_deviation_rate": 2.8, "stability": 85.2},
    "dqn": {"nsr_sim": 81.2, "nsr_real": 88.4, "path_deviation_rate": 3.5, "stability": 73.6},
}
FAULT_RECOVERY_S = 1.2
"""Average fault recovery time of the improved algorithm (stated with Tables 2 and 4), seconds."""

# Table 3: decision time (simulation, real scene), response time, path planning time, seconds.
TABLE3: dict[str, dict[str, float]] = {
    "improved_reinforce": {"decision_sim_s": 0.85, "decision_real_s": 0.68, "response_s": 0.45, "planning_s": 0.35},
    "reinforce": {"decision_sim_s": 1.0, "decision_real_s": 0.8, "response_s": 0.50, "planning_s": 0.40},
    "ddpg": {"decision_sim_s": 1.15, "decision_real_s": 0.86, "response_s": 0.60, "planning_s": 0.25},
    "dqn": {"decision_sim_s": 1.05, "decision_real_s": 0.87, "response_s": 0.50, "planning_s": 0.30},
}

# Table 4: NSR of the improved algorithm in the extreme scenes (%); only these are stated.
TABLE4: dict[str, dict[str, float]] = {
    "improved_reinforce": {"heavy_rain": 88.2, "thick_fog": 85.5, "dense_static": 90.3, "dynamic_lane_change": 89.7},
}
OPTICAL_FLOW_NSR_GAIN = 9.2
"""NSR gain in dynamic-obstacle scenes from the optical-flow prediction (percentage points, with Table 4)."""

TABLE5_CLAIM = "significant differences (one-way ANOVA + Tukey HSD, alpha 0.05) on all core indicators"
"""Table 5: the paper states significance on every core indicator; the text gives no F or p values."""
TABLE5_ALPHA = 0.05

# Table 6 (ablation): stated differences, percentage points, relative to "REINFORCE + ACA".
TABLE6_DELTAS: dict[str, dict[str, float]] = {
    "ir_resblock": {"nsr": 2.2, "accuracy": 2.1, "path_deviation_rate": -0.9},
    "ir_attention_only": {"nsr": 0.8, "accuracy": 1.4, "path_deviation_rate": -0.4},
}
TABLE6_FULL_OVER_RESBLOCK_NSR = 2.0
"""Full model (ResBlock + attention) over the ResBlock-only model, NSR points."""
TABLE6_NSR: dict[str, float] = {
    "improved_reinforce": 92.5,
    "ir_resblock": 92.5 - TABLE6_FULL_OVER_RESBLOCK_NSR,
    "ir_aca": 92.5 - TABLE6_FULL_OVER_RESBLOCK_NSR - TABLE6_DELTAS["ir_resblock"]["nsr"],
    "ir_attention_only": (92.5 - TABLE6_FULL_OVER_RESBLOCK_NSR - TABLE6_DELTAS["ir_resblock"]["nsr"]
                          + TABLE6_DELTAS["ir_attention_only"]["nsr"]),
}
"""NSR per ablation row: the full model's 92.5 (Table 2) and values *derived* from the stated differences."""

# Table 7: the improved algorithm against PPO, SAC and Transformer-DRL.
TABLE7: dict[str, dict[str, float]] = {
    "improved_reinforce": {"nsr_sim": 92.5, "nsr_real": 92.3, "decision_sim_s": 0.85, "accuracy": 95.7,
                           "macro_recall": 91.2, "path_deviation_rate": 2.1, "stability": 93.5},
    "transformer_ppo": {"decision_sim_s": 1.18},
}
TABLE7_NSR_MARGIN = (2.3, 4.0)
"""The improved algorithm's NSR is stated as 2.3–4.0 points above PPO, SAC and Transformer-DRL."""

# Table 8: averages over the robustness scenes on a Jetson Xavier NX.
TABLE8: dict[str, dict[str, float]] = {
    "improved_reinforce": {"nsr_mean": 91.7, "latency_ms": 18.9, "latency_spread_ms": 0.6, "compute_load": 43.2,
                           "memory_mb": 48.5, "path_deviation_rate": 2.3},
    "reinforce": {"nsr_mean": 91.7 - 3.5},
    "ddpg": {"nsr_mean": 91.7 - 1.0},
    "transformer_ppo": {"nsr_mean": 91.7 - 2.0},
}
"""Other algorithms' NSR derived from the stated differences to the improved algorithm."""

# Table 9: the improved algorithm on three Jetson boards, as stated (ranges over the boards).
TABLE9_PLATFORMS = ("NVIDIA Jetson Nano", "NVIDIA Jetson TX2", "NVIDIA Jetson Xavier NX")
TABLE9_CLAIMS: dict[str, Any] = {
    "memory_mb": (45.2, 48.5),
    "memory_reduction_pct": (39.9, 42.5),
    "peak_gpu_utilisation_reduction_pct": (17.7, 26.2),
    "latency_reduction_pct": (44.6, 49.7),
    "latency_max_ms": 60.0,
    "power_reduction_pct": (30.1, 30.7),
    "power_max_w": 16.0,
    "temperature_reduction_c": (14.0, 16.0),
}

TABLE10_CLAIM = "every algorithm drops against the controlled scenes; the improved algorithm stays best"
"""Table 10 (urban): the text states only the ranking, no numbers."""

# Figures (approximate values read from the text).
FIG8 = {"accuracy": 0.95, "accuracy_at_iteration": 300, "recall": 0.91, "recall_at_iteration": 400}
FIG9 = {
    "convergence": {"improved_reinforce": (1.0, 100), "reinforce": (0.65, 200), "ddpg": (0.6, 300), "dqn": (0.5, 400)},
    "runtime_s": {"improved_reinforce": (5, 15), "reinforce": (10, 20), "ddpg": (15, 35), "dqn": (30, 45)},
}
"""Fig 9: (convergence rate, at iteration) and (runtime at the start, after 500 iterations) per algorithm."""
FIG10 = {"rmse": 0.10, "mae": 0.09, "stable_after_iterations": 20}
FIG11 = {"value_accuracy": 1.0, "policy_accuracy": 1.0, "above_0.8_after_iterations": 300}
FIG12 = {"sliding_average_stable_after_points": 1000}
SAMPLE_EFFICIENCY = {0.7: {"nsr": 91.3, "accuracy": 94.5}, 0.5: {"nsr": 88.2, "accuracy": 92.1},
                     0.3: {"nsr": 82.5, "accuracy": 87.6}}
"""NSR and accuracy with 70 %, 50 % and 30 % of the training rounds (with Table 1)."""
TRAINING_ITERATIONS = 50_000
BATCH_SIZE = 64
