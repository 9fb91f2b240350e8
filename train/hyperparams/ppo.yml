# PPO with a frame stack on BallBeam-v0: the plain policy `make_controller("ppo")`, a network
# from a random start, nothing classical inside. Run keys: RUN_KEYS in
# ballbeam_apps/training/config.py; everything else goes to stable_baselines3.PPO.
# Sized for 30 min on 2 cores with the native vector env (docs/learning.md).
BallBeam-v0:
  n_envs: 32                # one vector env, 32 benches; 8192 samples per rollout
  n_timesteps: !!float 4.5e6
  policy: MlpPolicy
  frame_stack: 16           # 320 ms: ~4 updates of each Sharp sensor, and the last 16 commands
  env_kwargs:
    randomize: true
    reference: mixed        # random steps, squares and sines of random size and period
    randomization:
      recalibrate_sensors: true  # the firmware's table is each drawn unit's own (as evaluated)
  reward:                   # TrainingRewardWrapper: linear tracking + a sharp hold near target
    tracking: 1.0
    scale: 0.25
    precise: 2.0            # 2 exp(−|e|/4 mm): the hold inside the 7 mm settling band
    precise_scale: 0.004
    approach: 0.2           # − 0.2 exp(−|e|/20 mm) min(|ė|/0.1 m/s, 1): arriving fast overshoots
    approach_scale: 0.02
    approach_speed: 0.1
    tilt: 0.05
    smooth: 0.05
    terminal: 30.0          # once, when the ball is lost
  normalize:
    norm_obs: true
    norm_reward: true
  n_steps: 256
  batch_size: 2048
  gamma: 0.99               # 2 s horizon: a 350 mm transfer and its landing
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: lin_5e-4
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: {pi: [32, 32], vf: [128, 128]}  # actor 96-32-32-1: 4 128 multiply-adds, the Uno's size
    activation_fn: tanh
    log_std_init: -1.6      # σ = 0.2 of ±20°
  eval_freq: 500000
  eval_randomized: 3        # also the three tests on randomised benches (reset seeds 500+i)
  eval_settle_weight: 10    # missing the 1.5 s settling target outweighs a smaller error
  eval_settle_scope: nominal  # settling counted on the nominal square test only
  checkpoint_freq: 1000000
