# Delay-compensating avatar, kind ca_lead_v1 (chronos_py.core.lead): a naive avatar that
# phase-locks a lead ahead of the group; the lead is kappa * omega_hat * L, where L is the loop lag
# the avatar measures from the humans' response to a small phase dither, shrunk in strongly coupled
# groups; the dither is kept just large enough for the humans' response to be measured.
# Reproduce: python research/cem_lead.py --config research/policies/ca_lead.yaml --out research/policies/ca_lead.pt
# Trained by the cross-entropy method (chronos_py.policy.lead_trainer) on random groups (5 or 7
# humans, ring or complete, per-edge gain 0.1-2 rad/s log-uniform, the avatar connected to all),
# each human with its own reaction delay, the group's U[0, 0.3] s plus U[-0.05, 0.05] s per human,
# that the avatar is not told; fitness =
# mean gain in <r_net> over the naive avatar on the same groups and noise, losses counted 4x.
# The search starts from the physical guess kappa = 1 (lead = omega * L exactly).
algorithm: cem_lead
name: ca_lead
seed: 11
generations: 12
population: 14
elite_fraction: 0.25
groups_per_generation: 48
episode_seconds: 300.0
dt: 0.01
n_humans: [5, 7]
graphs: [ring, complete]
coupling: [0.1, 2.0]
omega_center: [2.5, 6.0]
omega_spread: [0.2, 3.5]
jitter_std: [0.1, 0.4]
delay_seconds: [0.0, 0.3]
delay_spread_s: 0.05
loss_weight: 3.0
init_mean: {gain: 4.0, dither: 0.2, dither_response: 0.03, dither_period_s: 2.0,
            response_time_s: 20.0, kappa: 1.0, coupling_scale: 1.0, lead_time_s: 5.0}
init_std: 0.3
min_std: 0.03
fixed: {lead0: 0.0, lead_min: 0.0, lead_max: 1.6, warmup_s: 5.0, max_lag_s: 0.6, naive_pole_rate: 30.0}
eval_seconds: 300.0
eval_jitter_std: 0.3
