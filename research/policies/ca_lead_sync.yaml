# Delay-compensating avatar with a synchrony gate, kind ca_lead_sync_v1
# (chronos_py.core.lead): ca_lead's law (a naive avatar that phase-locks a lead kappa * omega_hat * L
# ahead of the group, L the loop lag it measures from the humans' response to a small dither, the
# lead shrunk as 1 / (1 + (G / coupling_scale)^2) with the humans' response gain G), with its phase
# tracking and its lead scaled by g = clip((sync_low + sync_width - r_bar) / sync_width, 0, 1),
# r_bar the observed humans' order parameter averaged over sync_time_s. A group that already holds
# itself together (r_bar high) gets exactly the naive avatar; a poorly synchronized one the full law.
# Reproduce: python research/cem_lead.py --config research/policies/ca_lead_sync.yaml --out research/policies/ca_lead_sync.pt
# ca_lead.yaml's training groups, fitness and budget (random groups, 5 or 7 humans, ring or complete,
# per-edge gain 0.1-2 rad/s, the group's reaction delay U[0, 0.3] s + U[-0.05, 0.05] s per human, not
# told to the avatar; fitness = gain in <r_net> over the naive avatar, losses 4x; the avatar sees the
# humans' phases; 16 candidates), plus: half the groups have one member 0.8-3 rad/s from the centre
# and the others within 0.1-0.8 rad/s of it (a tight group and one who differs, the structure of
# Alderisio group 1, which the uniform spreads almost never draw). Starts from kappa = 1.
algorithm: cem_lead
name: ca_lead_sync
seed: 13
generations: 12
population: 16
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
outlier_probability: 0.5
outlier_offset: [0.8, 3.0]
outlier_cluster_spread: [0.1, 0.8]
loss_weight: 3.0
search: [gain, dither, dither_response, dither_period_s, response_time_s, kappa, lead_time_s,
         sync_low, sync_width, sync_time_s, coupling_scale]
init_mean: {gain: 5.3, dither: 0.18, dither_response: 0.021, dither_period_s: 1.5,
            response_time_s: 18.0, kappa: 1.0, lead_time_s: 2.1,
            sync_low: 0.7, sync_width: 0.1, sync_time_s: 5.0, coupling_scale: 1.0}
init_std: 0.3
min_std: 0.03
fixed: {lead0: 0.0, lead_min: 0.0, lead_max: 1.6, warmup_s: 5.0, max_lag_s: 0.6, naive_pole_rate: 30.0,
        hold_implausible: 1.0, sync_gate: 1.0}
eval_seconds: 300.0
eval_jitter_std: 0.3
