# The learned lead-choosing CA (kind ca_dqn_lead_v1, chronos_py.policy.lead_dqn): a dueling double
# DQN that every second picks the avatar's regime - the naive avatar, or phase-locking a lead of
# 0 / 0.3 / ... / 1.5 rad ahead of the observed humans - from what the avatar can measure: the
# humans' loop lag and response to a small phase dither (only while it leads), their synchrony
# over 3 s and 15 s, the spread of their velocities, the group frequency, and what its host tells
# it (its own gain to the humans, the graph's density).
# Why a slow decision among leads: under a reaction delay the best avatar leads the group by an
# amount that depends on the group and the delay and pays off over seconds; the paper's DQN acts
# every 10 ms with a 0.1 s horizon. Here gamma = 0.9 per 1 s decision (a ~10 s horizon), and the
# reward is the humans' <r_net> over the decision minus that of a naive twin of the same group
# under the same noise (the same greedy policy, far less variance).
# Training groups (never the literature groups, which are the test): ring (70 %) or complete,
# 5 or 7 humans, per-edge gain log-uniform 0.1-2 rad/s (the avatar's edges too), frequencies
# uniform around a centre in 2.5-6 rad/s or (50 %) a tight cluster with one outlier 0.8-3 rad/s
# away, per-step jitter 0.1-0.4 rad/s, the group's reaction delay U[0, 0.35] s (none in 20 %)
# +- 0.03 s per human, random or common initial phases, 60 s episodes.
# Reproduce: chronos-train --config policies/ca_dqn_lead.yaml --out policies/ca_dqn_lead.pt
algorithm: dqn_lead
name: ca_dqn_lead
seed: 7
iterations: 87
eps_decay_iterations: 64
time_budget_s: 1800.0
groups: 64
episode_seconds: 60.0
