# Candidate default CA: policies/ca_dqn_lead.yaml with more strongly coupled, widely spread
# groups, no lead_cost, trained longer; the shipped delay prior. What differs: strong_probability
# 0.25 (shipped 0; per-edge 0.8-2.5 rad/s, frequencies +-1.5-4 rad/s), 116 iterations with eps
# over 85 (shipped 87 / 64). Why: the strong family is the training analogue of Calabrese's group
# (strong coupling, wide spread, where no lead pays once the humans are delayed); the shipped
# share of no-delay groups (0.2) is kept, to tell the strong family's effect from the delay
# prior's (ca_dqn_lead_zd35s25_i143 changes both); the iterations keep as many delayed ordinary
# group-episodes as the shipped config (116 x 0.8 x 0.75 = 87 x 0.8).
# Everything else as the shipped config (seed 7).
# Reproduce: chronos-train --config research/policies/ca_dqn_lead_s25_i116.yaml --out OUT.pt
algorithm: dqn_lead
name: ca_dqn_lead_s25_i116
seed: 7
iterations: 116
eps_decay_iterations: 85
time_budget_s: 1800.0
groups: 64
episode_seconds: 60.0
strong_probability: 0.25
