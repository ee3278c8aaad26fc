# Delay-compensating avatar, kind ca_lead_v1, trained on what a server-hosted avatar
# sees: the humans' phases as Algorithm 1 estimates them from 40 Hz hand positions
# A± cos(theta) + motor noise (chronos_py.core.observation), extrapolated inside each tick.
# Reproduce: python research/cem_lead.py --config research/policies/ca_lead_obs.yaml --out research/policies/ca_lead_obs.pt
# Same law, training groups and fitness as policies/ca_lead.yaml (random groups, each human with
# its own reaction delay the avatar is not told, fitness = gain in <r_net> over the naive avatar,
# which sees the same estimates, losses counted 4x); the search also covers the estimate's
# safeguards (dither floor, noise floor / SNR gate) that ca_lead_net.pt had set by hand. A response
# phase that is no lag (noise) holds the lag estimate (hold_implausible: 1) instead of reading as
# L = 0. Starts from the result of a first search with the same settings but without the hold.
algorithm: cem_lead
name: ca_lead_obs
seed: 12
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
observation: estimated
amplitude: [2.5, 3.5]
motor_noise_std: [0.0, 0.1]
search: [gain, dither, dither_response, dither_period_s, response_time_s, kappa, coupling_scale,
         lead_time_s, dither_min, min_snr]
init_mean: {gain: 7.22, dither: 0.376, dither_response: 0.0381, dither_period_s: 1.36,
            response_time_s: 15.6, kappa: 0.794, coupling_scale: 2.04, lead_time_s: 2.95,
            dither_min: 0.132, min_snr: 1.01}
init_std: 0.2
min_std: 0.03
fixed: {lead0: 0.0, lead_min: 0.0, lead_max: 1.6, warmup_s: 5.0, max_lag_s: 0.6, naive_pole_rate: 30.0,
        hold_implausible: 1.0}
eval_seconds: 300.0
eval_jitter_std: 0.3
