"""Plan in an environment no demonstration saw and print how well the plan reaches the goal.

A primitive learned from bumps of height 0.2, 0.4, 0.6 and 0.8 m plans for h = 0.5 m and for a
new goal: the GPR predicts the style, the PDMP's closed form rolls it out.
"""

import numpy as np

import pdmp

heights = [0.2, 0.4, 0.6, 0.8]
t = np.linspace(0.0, 2.0, 201)
positions = [np.column_stack([t, h * np.sin(np.pi * t / 2.0) ** 2]) for h in heights]
primitive = pdmp.learn_primitive([t] * len(heights), positions, np.array(heights)[:, None])

q0, goal = np.array([0.0, 0.0]), np.array([2.5, 0.1])
plan = primitive.plan(np.array([0.5]), q0, goal)
goal_error = float(np.linalg.norm(plan.positions[-1] - goal))
print(f"peak height: {plan.positions[:, 1].max():.3f} m (unseen environment h = 0.5 m)")
print(f"GP variance: {plan.gp_variance:.3f}, plan time: {plan.plan_time_ms:.1f} ms")
print(f"goal error: {goal_error:.4f} m")
