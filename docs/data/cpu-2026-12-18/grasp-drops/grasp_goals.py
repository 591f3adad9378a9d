"""Grasp calls in a trace.py output (``python grasp_goals.py OUT.npz [--fixed-k]``): the goal's
height above the cube centre (z parameter, table frame) against where the EE site ended, the
initial stiffness the call asked for (mass-normalised, 1/s^2; ``--fixed-k``: MAPLE's fixed
150) and whether the cube was held at the call's end. Only calls started without the cube in
hand."""

import sys

import numpy as np

GRASP, K_MIN, K_MAX = 2, 10.0, 300.0
d = np.load(sys.argv[1])
fixed_k = "--fixed-k" in sys.argv
T, N = d["needs"].shape
rows = []  # goal dz, EE end dz, held, steps, Kz
for e in range(N):
  cur, t0, held0, p, c0 = None, 0, False, None, None
  for t in range(T):
    if d["needs"][t, e]:
      cur, t0, p = int(np.argmax(d["a"][t, e, :5])), t, d["a"][t, e, 5:]
      c0 = d["cube"][t - 1, e] if t > 0 else d["cube"][0, e]
      held0 = t > 0 and bool(d["grasped"][t - 1, e])
    if d["done"][t, e] and cur == GRASP and not held0:
      goal_z = 0.80 + 0.05 * (np.clip(p[2], -1, 1) + 1) / 2 + (d["tz"][t, e] - 0.80)
      kz = 150.0 if fixed_k else K_MIN + (K_MAX - K_MIN) * (np.clip(p[6], -1, 1) + 1) / 2
      rows.append((goal_z - c0[2], d["ee"][t, e, 2] - c0[2], d["grasped"][t, e], t - t0 + 1, kz))
    if d["epdone"][t, e]:
      break
r = np.array(rows)
print(f"grasp calls started without the cube: {len(r)}, held at their end {r[:, 2].mean():.2f}")
print(
  f"goal above the cube centre {100 * r[:, 0].mean():.1f} +- {100 * r[:, 0].std():.1f} cm, EE site "
  f"at the end {100 * r[:, 1].mean():.1f} +- {100 * r[:, 1].std():.1f} cm, Kz {r[:, 4].mean():.0f}"
  f" +- {r[:, 4].std():.0f} 1/s^2"
)
for lo, hi in [(-1, 0.0), (0.0, 0.01), (0.01, 0.02), (0.02, 0.025), (0.025, 0.03), (0.03, 1)]:
  m = (r[:, 0] >= lo) & (r[:, 0] < hi)
  if m.sum():
    print(
      f"goal dz {100 * lo:+.1f}..{100 * hi:+.1f} cm: n {m.sum():3d} held {r[m, 2].mean():.2f}, "
      f"EE end {100 * r[m, 1].mean():.1f} cm, {r[m, 3].mean():.1f} steps, "
      f"Kz {r[m, 4].mean():.0f}"
    )
for lo, hi in [(0, 0.02), (0.02, 0.025), (0.025, 0.03), (0.03, 1)]:
  m = (r[:, 1] >= lo) & (r[:, 1] < hi)
  if m.sum():
    print(f"EE end dz {100 * lo:.1f}..{100 * hi:.1f} cm: n {m.sum():3d} held {r[m, 2].mean():.2f}")
