"""Hyperparameters of the learned policies (rl-baselines3-zoo style yml, keyed by env id).

This folder ships as the resource package ``ballbeam_apps.training.hyperparams``.
"""
