# RecurrentPPO (sb3-contrib) on BallBeam-v0: an LSTM instead of the frame stack (frame_stack 1:
# the current observation only). Run keys as in ppo.yml.
BallBeam-v0:
  n_envs: 4
  n_timesteps: !!float 8e5
  policy: MlpLstmPolicy
  frame_stack: 1
  env_kwargs:
    randomize: true
    reference: mixed
  reward:
    tracking: 0.6
    scale: 0.2
    precise: 0.2
    precise_scale: 0.02
    tilt: 0.1
    smooth: 0.1
  normalize:
    norm_obs: true
    norm_reward: true
  n_steps: 512
  batch_size: 256
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: lin_4e-4
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
    log_std_init: -1.0
    lstm_hidden_size: 64
    n_lstm_layers: 1
    enable_critic_lstm: true
  eval_freq: 50000
  checkpoint_freq: 100000
