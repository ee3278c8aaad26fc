# Candidate default CA: research/policies/ca_dqn_lead_zd35s10_i119.yaml (zero_delay_probability
# 0.35, strong_probability 0.1, 119 iterations, eps over 88; seed 7, the rest as
# policies/ca_dqn_lead.yaml) with ensemble_heads: 5 - five independent dueling Q heads
# (chronos_py.policy.lead_ensemble), each its own initialisation, target network and minibatches,
# exploration on their mean. What it changes: the decision only; the exported module scores a lead
# by the heads' mean less `pessimism` standard deviations of the heads' advantage over naive.
# Why: where the lead Q-values differ from Q(naive) by less than the network's error, the first
# maximum of six noisy lead estimates against one naive estimate is a lead more often than not
# (docs/notes/policies-ca-dqn-lead.md); the heads' disagreement measures that error per state,
# where a constant margin charged every state alike. pessimism is chosen after training on
# training groups (research/select_pessimism.py) and set by re-export
# (python -m chronos_py.policy.lead_ensemble OUT.heads.pt NEW.pt --pessimism P).
# Reproduce: chronos-train --config research/policies/ca_dqn_lead_ens5.yaml --out OUT.pt
algorithm: dqn_lead
name: ca_dqn_lead_ens5
seed: 7
iterations: 119
eps_decay_iterations: 88
time_budget_s: 1800.0
groups: 64
episode_seconds: 60.0
zero_delay_probability: 0.35
strong_probability: 0.1
ensemble_heads: 5
