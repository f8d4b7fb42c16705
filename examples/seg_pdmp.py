"""Segment a demonstration into phases with the seg-PDMP API (zero-crossing velocity).

The demonstration makes two out-and-back strokes in x while drifting in y: x's velocity crosses
zero three times, so `pdmp.segment_demonstration` cuts it into four phases.
"""

import numpy as np

import pdmp

times = np.linspace(0.0, 4.0, 401)
u = times / 4.0
positions = np.column_stack([np.sin(2 * np.pi * u) ** 2, 0.2 * u + 0.1 * np.sin(2 * np.pi * u)])

criterion = pdmp.SegmentationCriterion("zcv", variable=0, threshold=0.02, min_phase_s=0.2)
segments = pdmp.segment_demonstration(times, positions, criterion,
                                      phase_names=["out", "back", "out", "back"])
for segment in segments:
    start, end = times[segment.start_index], times[segment.end_index]
    print(f"phase {segment.phase}: {start:.2f} s to {end:.2f} s, "
          f"x from {segment.positions[0, 0]:.2f} to {segment.positions[-1, 0]:.2f}")
print(f"phases: {len(segments)}")
