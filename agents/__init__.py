"""Reinforcement-learning agents: parameter-shared PPO (SB3) and the learned DWA weights.

Optional extra ``rl`` (torch, stable-baselines3, supersuit, tensorboard). ``acodwa_env`` never
imports this package.
"""
