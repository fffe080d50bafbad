# ReacherVertical-v2 (SPEC §1): reach a target in the arm's vertical plane.
name: reacher_vertical
max_episode_steps: 100
num_envs: 1
