"""Learn a parametric DMP from a few synthetic demonstrations and print its style parameters.

Each demonstration goes from (0, 0) to (2, 0) over a bump of height h, the environment
parameter; `pdmp.learn_primitive` fits the PDMP (style parameters from an SVD of the forcing
terms) and the GPR mapping from h to the style.
"""

import numpy as np

import pdmp

heights = [0.2, 0.4, 0.6, 0.8]
t = np.linspace(0.0, 2.0, 201)
positions = [np.column_stack([t, h * np.sin(np.pi * t / 2.0) ** 2]) for h in heights]

primitive = pdmp.learn_primitive([t] * len(heights), positions, np.array(heights)[:, None])
styles = primitive.pdmp.style_matrix_  # (M, L): one style vector per demonstration
print(f"demonstrations: {len(heights)}, style parameters: {styles.shape[1]}")
for height, style in zip(heights, styles, strict=True):
    print(f"h = {height:.1f} m: style = {np.array2string(style, precision=3)}")
