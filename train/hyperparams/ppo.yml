# PPO with a frame stack on BallBeam-v0 (rl-baselines3-zoo style: one block per environment id).
# Run keys: n_envs, n_timesteps, policy, normalize, frame_stack, env_kwargs, eval_freq,
# eval_randomized, eval_settle_weight, checkpoint_freq, vec_env, reward, residual; everything
# else goes to stable_baselines3.PPO.
# Sized for a 30-minute run on a 2-core machine: 4 SubprocVecEnv workers (batching the policy
# forward pass over 4 envs is ~15 % faster than 2 on 2 cores), ~500-700 steps/s on a shared
# machine; `--max-wall 1500` caps the run at 25 min. The shipped policy is this block's best
# evaluation (docs/learning.md: the runs tried and what each measured).
BallBeam-v0:
  n_envs: 4
  n_timesteps: !!float 8e5
  policy: MlpPolicy
  # 16 frames = 320 ms: about four updates of each Sharp sensor (39.4 / 37.5 ms, one period
  # old), enough to estimate the ball's speed, plus the last 16 commands (servo slew, backlash).
  frame_stack: 16
  env_kwargs:
    randomize: true
    reference: mixed        # random steps, squares and sines of random size and period
    # Train on *miscalibrated* randomised benches (the firmware keeps seed 1's calibration
    # table for the drawn sensor units, readings off by up to ~50 mm near the ends): a harsher
    # spread than the recalibrated benches the evaluation uses (Randomization's default). The
    # shipped policy was trained so; on recalibrated benches it lost no ball (docs/learning.md).
    randomization:
      recalibrate_sensors: false
  # A residual on seed 1's PD: the policy sees the PD's action in every frame and adds up to
  # ±scale (action units; 0.5 = ±10°) to it. A plain policy (no `residual` key) learned faster
  # transitions but held 140-150 mm for a 175 mm target (fear of the 225 mm edge) and reached
  # +27 %/-47 %/-34 % against the PD's error (square/sine/steps) in 800k steps; the residual
  # beat the PD on all three at its first evaluation (100k steps). `base: lqr_bench` (seed 2's
  # LQR, bench retuning) is more accurate but overshoots past the sensed travel on some
  # randomised benches (docs/learning.md, runs 5-8).
  residual:
    base: pd
    scale: 0.5
  # Linear tracking term (every mm of a 350 mm step counts) + a sharp term near the target.
  # (Also available: `terminal`, a penalty for a lost ball; see docs/learning.md, run 3.)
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
  eval_freq: 100000
  # Randomised benches (reset seeds 500+i) the callback also scores, a lost ball costing 1
  # (0: the three nominal scenarios only, as for the shipped policy; runs 6-7 used 3).
  eval_randomized: 0
  checkpoint_freq: 200000
