# Model-predictive avatar for exact phases (the simulated studies), kind ca_plan_v1
# (chronos_py.core.planner): it fits a delayed Kuramoto model of the humans it watches (each one's
# frequency, the shared coupling, the avatar's pull and the loop lag L, by least squares over the
# last 120 s), simulates that model 60 s ahead under the naive avatar and under each candidate
# lead, and leads by the one predicted best (or stays naive). It is not told the humans' delay;
# it is told the graph and its own coupling.
# Reproduce: chronos-train --config research/policies/ca_plan.yaml --out research/policies/ca_plan.pt
# Nothing is trained by gradient or search: the model is fitted online. Offline, one of the
# candidate settings below is picked by the lead trainer's fitness (mean gain in <r_net> over the
# naive avatar, losses counted 4x) on fresh random groups drawn like ca_lead.yaml's (5 or 7
# humans, ring or complete, per-edge gain 0.1-2 rad/s, the group's delay U[0, 0.3] s plus
# U[-0.05, 0.05] s per human), never on the literature groups.
algorithm: plan
name: ca_plan
seed: 101
groups: 48
params: {gain: 5.3, sample_s: 0.025, window_s: 120.0, warmup_s: 30.0, plan_every_s: 15.0,
         horizon_s: 60.0, max_lag_s: 0.4, n_samples: 4, ridge: 0.001, chunk_steps: 25,
         naive_pole_rate: 30.0, seed: 0}
candidates:
  - {margin: 0.003}
  - {margin: 0.01}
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
eval_seconds: 300.0
eval_jitter_std: 0.3
