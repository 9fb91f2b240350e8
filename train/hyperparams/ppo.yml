# PPO with a frame stack on BallBeam-v0 (rl-baselines3-zoo style: one block per environment id).
# Run keys: n_envs, n_timesteps, policy, normalize, frame_stack, env_kwargs, eval_freq,
# eval_randomized, eval_settle_weight, checkpoint_freq, vec_env, reward, residual; everything
# else goes to stable_baselines3.PPO.
# Sized for a 30-minute run on a 2-core machine: 4 SubprocVecEnv workers (batching the policy
# forward pass over 4 envs is ~15 % faster than 2 on 2 cores), ~500-700 steps/s on a shared
# machine; `--max-wall 1500` caps the run at 25 min. The shipped policy is this block's best
# evaluation (docs/learning.md, run 17; the runs tried and what each measured).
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
    # Recalibrated randomised benches (Randomization's default, as the evaluation's): the
    # firmware's table is the drawn units' own. The PD-residual policy of 2026-12-15 was
    # trained on miscalibrated ones (recalibrate_sensors: false, readings off by up to ~50 mm
    # near the ends); a residual on lqr_fast on those lost balls (docs/learning.md, run 9).
    randomization:
      recalibrate_sensors: true
  # A residual on a classical controller: the policy sees its action in every frame and adds
  # up to ±scale (action units; 0.05 = ±1°) to it. The base is lqr_fast (seed 2's LQR
  # tracking a reference model, each Sharp reading at its own age); small authority, because
  # beyond ±2° the residual first adds overshoot to the transfers (runs 9-10). A plain policy
  # (no `residual` key) held 140-150 mm for a 175 mm target and stayed 27 % behind the PD on
  # the square test after 800k steps (run 1); a residual on the PD (base: pd, scale: 0.5) is
  # the policy of 2026-12-15 (docs/learning.md, runs 1-8).
  residual:
    base: lqr_fast
    scale: 0.05
  # Linear tracking term (every mm of a 350 mm step counts) + a sharp term exp(−|e|/7 mm) near
  # the target, weighed toward landing (run 12). (Also available: `terminal`, a penalty for a
  # lost ball; see docs/learning.md, run 3.)
  reward:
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
    log_std_init: -2.0      # σ = 0.14 of the residual's range: quieter exploration (run 13)
  eval_freq: 100000
  # Randomised benches (reset seeds 500+i) the callback also scores, a lost ball costing 1
  # (0: the three nominal scenarios only, as for the PD-residual policy).
  eval_randomized: 3
  # The selection's settling term: the issue's criterion, the nominal square test's 2 %
  # settling within 1.5 s, weighed so that a model that misses it loses to one that meets it.
  eval_settle_weight: 10
  eval_settle_scope: nominal
  checkpoint_freq: 200000
