"""Grasp calls of a trace.py output (``python grasp_offsets.py OUT.npz``) by how far the EE site
ended from the cube's centre in xy: how many, how many held the cube at the call's end, and how
many of those then lifted it to success before the cube left the hand. Only calls started
without the cube in hand, before the episode's first success."""

import sys

import numpy as np

GRASP = 2  # Lift's local index of grasp (skills: atomic, reach, grasp, push, open)
d = np.load(sys.argv[1])
T, N = d["needs"].shape
rows = []  # xy offset at the call's end, held at its end, success later in the episode
for e in range(N):
  start, cur = None, None
  for t in range(T):
    if d["needs"][t, e]:
      cur, start = int(np.argmax(d["a"][t, e, :5])), t
      held0 = t > 0 and bool(d["grasped"][t - 1, e])
    if cur == GRASP and d["done"][t, e] and not held0:
      off = np.linalg.norm(d["ee"][t, e, :2] - d["cube"][t, e, :2])
      later = bool(d["succ"][t:, e].max() > 0.5)
      rows.append((off, bool(d["grasped"][t, e]), later))
    if d["epdone"][t, e] or d["succ"][t, e] > 0.5:
      break
r = np.array(rows, float)
print(f"{len(r)} grasp calls started without the cube (before success)")
for lo, hi in [(0, 0.005), (0.005, 0.01), (0.01, 0.015), (0.015, 0.02), (0.02, 0.025), (0.025, 1)]:
  m = (r[:, 0] >= lo) & (r[:, 0] < hi)
  if m.sum():
    print(
      f"EE site {100 * lo:.1f}-{100 * hi:.1f} cm off in xy: {int(m.sum()):3d} calls, held at the "
      f"end {r[m, 1].mean():.2f}, success later in the episode {r[m, 2].mean():.2f}"
    )
