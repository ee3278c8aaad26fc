# Candidate default CA: research/policies/ca_dqn_lead_zd35s10.yaml (zero_delay_probability 0.35,
# strong_probability 0.1, no lead_cost) trained longer: 119 iterations, eps over 88 (shipped and
# zd35s10: 87, eps over 64). Why: zd35s10 chose smaller leads than the shipped policy in group 1
# under delay (docs/notes/policies-ca-dqn-lead.md); it trains on fewer delayed ordinary groups
# (0.65 x 0.9 of the groups, shipped 0.8). 119 iterations give it as many delayed ordinary
# group-episodes as the shipped config (119 x 0.585 = 87 x 0.8).
# Base: policies/ca_dqn_lead.yaml with two changes to the training groups, no
# lead_cost. What differs: zero_delay_probability 0.35 (shipped 0.2) and strong_probability 0.1
# (shipped 0; a strongly coupled, widely spread group: per-edge 0.8-2.5 rad/s, spread +-1.5-4).
# Why: before the loop-lag estimate exists (it is measured only while leading) the first
# decisions follow the prior over the training delays; a prior less sure of a delay should lead
# less in the first seconds at tau = 0, while the agent still leads (lead 0 / 0.3 carry the dither
# that measures the lag), unlike lead_cost, which made it lead, and so measure, less.
# Everything else as the shipped config (seed 7).
# Reproduce: chronos-train --config research/policies/ca_dqn_lead_zd35s10_i119.yaml --out OUT.pt
algorithm: dqn_lead
name: ca_dqn_lead_zd35s10_i119
seed: 7
iterations: 119
eps_decay_iterations: 88
time_budget_s: 1800.0
groups: 64
episode_seconds: 60.0
zero_delay_probability: 0.35
strong_probability: 0.1
