import numpy as np, sys
d = np.load(sys.argv[1] if len(sys.argv) > 1 else "/work/diag/trace_out.npz")
tz = d["tz"][0]; succ = d["succ_any"]
print("n", len(succ), "success", succ.mean())
bins = np.linspace(0.78, 0.82, 5)
for lo, hi in zip(bins[:-1], bins[1:]):
  m = (tz >= lo) & (tz < hi)
  print(f"table {lo:.2f}-{hi:.2f}: n {m.sum():3d} success {succ[m].mean():.2f}")
# first grasp of each episode: dz = ee z - cube z at its end, grasped?
T, N = d["needs"].shape
k = 5
rows = []
for e in range(N):
  start = None
  for t in range(T):
    if d["needs"][t, e]: start = t; p = int(np.argmax(d["a"][t, e, :k]))
    if d["done"][t, e] and start is not None and p == 2:
      rows.append((e, d["ee"][t, e, 2] - d["cube"][t, e, 2], d["grasped"][t, e], d["width"][t, e],
                   np.linalg.norm(d["ee"][t, e, :2] - d["cube"][t, e, :2]), tz[e]))
    if d["epdone"][t, e]: break
r = np.array(rows)
print("grasp calls", len(r), "grasped at end", r[:, 2].mean())
for lo, hi in [(0, .02), (.02, .025), (.025, .03), (.03, .035), (.035, .05), (.05, 1)]:
  m = (r[:, 1] >= lo) & (r[:, 1] < hi)
  if m.sum(): print(f"site-cube dz {lo:.3f}-{hi:.3f}: n {m.sum():3d} grasped {r[m,2].mean():.2f}  xy err {r[m,4].mean():.3f}")
for lo, hi in [(0, .005), (.005, .01), (.01, .015), (.015, .02), (.02, 1)]:
  m = (r[:, 4] >= lo) & (r[:, 4] < hi)
  if m.sum(): print(f"xy err {lo:.3f}-{hi:.3f}: n {m.sum():3d} grasped {r[m,2].mean():.2f}")
