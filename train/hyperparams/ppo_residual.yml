# PPO with a frame stack on BallBeam-v0, a residual on lqr_fast (`make_controller("ppo_residual")`). Run keys: RUN_KEYS in
# ballbeam_apps/training/config.py; everything else goes to stable_baselines3.PPO.
# Sized for about 30 min on 2 cores (`--max-wall 1500` caps it at 25 min).
BallBeam-v0:
  n_envs: 4                 # on 2 cores, batching the forward pass over 4 envs beats 2
  n_timesteps: !!float 8e5
  policy: MlpPolicy
  frame_stack: 16           # 320 ms: ~4 updates of each Sharp sensor, and the last 16 commands
  env_kwargs:
    randomize: true
    reference: mixed        # random steps, squares and sines of random size and period
    randomization:
      recalibrate_sensors: true  # the firmware's table is each drawn unit's own (as evaluated)
  residual:                 # the policy adds up to ±scale (action units; 0.05 = ±1°) to the base
    base: lqr_fast
    scale: 0.05
  reward:                   # TrainingRewardWrapper: linear tracking + exp(−|e|/7 mm) near target
    tracking: 0.3
    scale: 0.2
    precise: 0.5
    precise_scale: 0.007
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
    log_std_init: -2.0      # σ = 0.14 of the residual's range
  eval_freq: 100000
  eval_randomized: 3        # also the three tests on randomised benches (reset seeds 500+i)
  eval_settle_weight: 10    # missing the 1.5 s settling target outweighs a smaller error
  eval_settle_scope: nominal  # settling counted on the nominal bench's square test only
  checkpoint_freq: 200000
