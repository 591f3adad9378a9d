"""Lift success by table height and grasp outcomes by where each grasp ended:
``python analyze.py OUT.npz`` (a trace.py output)."""

import sys

import numpy as np

GRASP = 2  # Lift's local index of grasp (skills: atomic, reach, grasp, push, open)
d = np.load(sys.argv[1])
tz, succ = d["tz"][0], d["succ_any"]
print("n", len(succ), "success", succ.mean())
edges = np.linspace(0.78, 0.82, 5)
for lo, hi in zip(edges[:-1], edges[1:], strict=True):
  m = (tz >= lo) & (tz < hi)
  print(f"table {lo:.2f}-{hi:.2f}: n {m.sum():3d} success {succ[m].mean():.2f}")
T, N = d["needs"].shape
rows = []  # per grasp call at its end: (site above cube centre, grasped, xy distance)
for e in range(N):
  prim = None
  for t in range(T):
    if d["needs"][t, e]:
      prim = int(np.argmax(d["a"][t, e, :5]))
    if d["done"][t, e] and prim == GRASP:
      dz = d["ee"][t, e, 2] - d["cube"][t, e, 2]
      dxy = np.linalg.norm(d["ee"][t, e, :2] - d["cube"][t, e, :2])
      rows.append((dz, d["grasped"][t, e], dxy))
    if d["epdone"][t, e]:
      break
r = np.array(rows)
print("grasp calls", len(r), "grasped at end", r[:, 1].mean())
for lo, hi in [(0, 0.02), (0.02, 0.025), (0.025, 0.03), (0.03, 0.035), (0.035, 0.05), (0.05, 1)]:
  m = (r[:, 0] >= lo) & (r[:, 0] < hi)
  if m.sum():
    print(
      f"site-cube dz {lo:.3f}-{hi:.3f}: n {m.sum():3d} grasped {r[m, 1].mean():.2f}"
      f"  xy err {r[m, 2].mean():.3f}"
    )
for lo, hi in [(0, 0.005), (0.005, 0.01), (0.01, 0.015), (0.015, 0.02), (0.02, 1)]:
  m = (r[:, 2] >= lo) & (r[:, 2] < hi)
  if m.sum():
    print(f"xy err {lo:.3f}-{hi:.3f}: n {m.sum():3d} grasped {r[m, 1].mean():.2f}")
