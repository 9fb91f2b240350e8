# SAC on BallBeam-v0 with PPO's frame stack, reward and references. Run keys as in ppo.yml;
# everything else goes to stable_baselines3.SAC. One gradient step per env step.
BallBeam-v0:
  n_envs: 2
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  frame_stack: 16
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
    norm_reward: false
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.99
  tau: 0.005
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
  eval_freq: 25000
  checkpoint_freq: 50000
