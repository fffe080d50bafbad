# ReacherTurn-v2 (SPEC §1): turn a spinner until its tip reaches the target.
name: reacher_turn
max_episode_steps: 100
num_envs: 1
