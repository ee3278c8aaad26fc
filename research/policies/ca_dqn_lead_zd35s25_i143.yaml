# Candidate default CA: policies/ca_dqn_lead.yaml with more no-delay groups and more strongly
# coupled, widely spread groups, no lead_cost, trained longer. What differs:
# zero_delay_probability 0.35 (shipped 0.2), strong_probability 0.25 (shipped 0; per-edge
# 0.8-2.5 rad/s, frequencies +-1.5-4 rad/s), 143 iterations with eps over 105 (shipped 87 / 64).
# Why: the no-delay share makes the first decisions (before the lag estimate exists) less sure
# of a delay; the strong family is the training analogue of Calabrese's group (strong coupling,
# wide spread, where no lead pays once the humans are delayed), which the ordinary draws rarely
# give; the iterations keep as many delayed ordinary group-episodes as the shipped config
# (143 x 0.65 x 0.75 = 87 x 0.8), which the lead chosen in group 1 under delay depends on.
# Everything else as the shipped config (seed 7).
# Reproduce: chronos-train --config research/policies/ca_dqn_lead_zd35s25_i143.yaml --out OUT.pt
algorithm: dqn_lead
name: ca_dqn_lead_zd35s25_i143
seed: 7
iterations: 143
eps_decay_iterations: 105
time_budget_s: 1800.0
groups: 64
episode_seconds: 60.0
zero_delay_probability: 0.35
strong_probability: 0.25
