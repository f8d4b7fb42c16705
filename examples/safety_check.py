"""The safety criterion on a learned primitive: which environments make its motion unsafe.

A ball (disk in x, y) of radius 0.1 m at (1.0, 0.5) is the unsafe set; `pdmp.PrimitiveSafety`
predicts the style of each environment (bump height h) and checks every sampled step of the
motion against the set in style space.
"""

import numpy as np

import pdmp

heights = [0.2, 0.4, 0.6, 0.8]
t = np.linspace(0.0, 2.0, 201)
positions = [np.column_stack([t, h * np.sin(np.pi * t / 2.0) ** 2]) for h in heights]
primitive = pdmp.learn_primitive([t] * len(heights), positions, np.array(heights)[:, None])

ball = pdmp.Ball(states=("x", "y"), center=(1.0, 0.5), radius=0.1, name="ball")
safety = pdmp.PrimitiveSafety(primitive, [ball], ("x", "y"))
test_heights = np.array([[0.1], [0.5], [0.9]])
q0, goal = np.tile([0.0, 0.0], (3, 1)), np.tile([2.0, 0.0], (3, 1))
styles, result = safety.evaluate_environments(test_heights, q0, goal)
for height, safe, distance in zip(test_heights[:, 0], result.safe, result.signed_distance[:, 0],
                                  strict=True):
    verdict = "safe" if safe else "UNSAFE"
    print(f"h = {height:.1f} m: {verdict} (signed distance {distance:+.3f} m)")
