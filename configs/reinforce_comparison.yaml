# The paper's comparison setting for REINFORCE (Table 1 baselines): lr 1e-3, gamma 0.98.
# visnav train --algo reinforce --config configs/reinforce_comparison.yaml ...
learning_rate: 1.0e-3
gamma: 0.98
