# Candidate default CA: policies/ca_dqn_lead.yaml (the shipped config: seed 7, 87 iterations, eps
# over 64, the shipped delay prior) with ensemble_heads: 5 - five independent dueling Q heads
# (chronos_py.policy.lead_ensemble). What it changes: only the heads; the second candidate beside
# research/policies/ca_dqn_lead_ens5.yaml, which has the less certain delay prior. Why: to see the
# ensemble's decision with the prior of the shipped policy, which holds the largest lead in group 1
# under delay. pessimism chosen after training (research/select_pessimism.py) and set by re-export.
# Reproduce: chronos-train --config research/policies/ca_dqn_lead_shipped_ens5.yaml --out OUT.pt
algorithm: dqn_lead
name: ca_dqn_lead_shipped_ens5
seed: 7
iterations: 87
eps_decay_iterations: 64
time_budget_s: 1800.0
groups: 64
episode_seconds: 60.0
ensemble_heads: 5
