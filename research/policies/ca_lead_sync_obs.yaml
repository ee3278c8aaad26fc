# Delay-compensating avatar with a synchrony gate, kind ca_lead_sync_v1, trained on what a
# server-hosted avatar sees: the humans' phases as Algorithm 1 estimates them from 40 Hz hand
# positions A± cos(theta) + motor noise (chronos_py.core.observation), extrapolated inside each tick.
# Reproduce: python research/cem_lead.py --config research/policies/ca_lead_sync_obs.yaml --out research/policies/ca_lead_sync_obs.pt
# The law of ca_lead_sync.yaml (ca_lead's lead, with its tracking and lead scaled by the synchrony
# gate g); the training groups of ca_lead_sync.yaml (ca_lead's, plus half the groups a tight cluster
# and one member who differs); the observation model and the searched safeguards (dither floor,
# SNR gate) of ca_lead_obs.yaml. Starts from ca_lead_obs.pt's parameters and an open gate.
algorithm: cem_lead
name: ca_lead_sync_obs
seed: 14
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
observation: estimated
amplitude: [2.5, 3.5]
motor_noise_std: [0.0, 0.1]
search: [gain, dither, dither_response, dither_period_s, response_time_s, kappa, coupling_scale,
         lead_time_s, dither_min, min_snr, sync_low, sync_width, sync_time_s]
init_mean: {gain: 10.6, dither: 0.376, dither_response: 0.064, dither_period_s: 0.93,
            response_time_s: 10.9, kappa: 0.78, coupling_scale: 4.4, lead_time_s: 2.3,
            dither_min: 0.088, min_snr: 0.19, sync_low: 0.7, sync_width: 0.1, sync_time_s: 5.0}
init_std: 0.2
min_std: 0.03
fixed: {lead0: 0.0, lead_min: 0.0, lead_max: 1.6, warmup_s: 5.0, max_lag_s: 0.6, naive_pole_rate: 30.0,
        hold_implausible: 1.0, sync_gate: 1.0}
eval_seconds: 300.0
eval_jitter_std: 0.3
