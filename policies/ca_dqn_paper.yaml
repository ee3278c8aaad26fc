# The paper's training (§4.2), as faithfully as the paper allows.
# Reproduce: chronos-train --config policies/ca_dqn_paper.yaml --out policies/ca_dqn_paper.pt
# Stated by the paper: 3-128-64-11 ReLU, epsilon-greedy 0.1, Adam lr 1e-3, gamma 0.9, replay 100 000,
# batch 32, MSE, 500 episodes of 5 s, dt 0.01 s, c 1.25, 2 humans + avatar, complete graph,
# omega_i ~ U[3.4, 4.6], theta_i(0) ~ U[pi/4, 3pi/4], reward r_tot^2.
# Our choices where it is silent: eq. (1) coupling (no normalization), omega_a(0) = 0, omega_a in
# [-15, 15] (the original code), theta_a(0) drawn like the humans', true phases, a target network
# copied every 500 gradient steps, one gradient step every 4 env steps, learning after 1000
# transitions, bootstrapping through the 5 s time limit.
name: ca_dqn_paper
seed: 1
episodes: 500
num_envs: 1
hidden: [128, 64]
learning_rate: 0.001
gamma: 0.9
buffer_size: 100000
batch_size: 32
epsilon_start: 0.1
epsilon_end: 0.1
learning_starts: 1000
train_frequency: 4
gradient_steps: 1
target_update_interval: 500
double_dqn: false
loss: mse
eval_seconds: 300.0
eval_jitter_std: 0.3
env:
  dt: 0.01
  episode_seconds: 5.0
  n_humans: [2, 2]
  graphs: [complete]
  coupling: [1.25, 1.25]
  normalization: none
  omega_ranges: [[3.4, 4.6]]
  omega_jitter_std: [0.0, 0.0]
  theta0: [0.7853981633974483, 2.356194490309189]
  omega_a0: [0.0, 0.0]
  omega_bounds: [-15.0, 15.0]
  reward: r_tot2
  observation: "true"
