"""Decisions before the first success in a trace.py output (``python decisions.py OUT.npz``):
what the policy picks when the cube is held at decision time, and how a reach started while
holding ends (success during the call / still held / dropped)."""

import collections
import sys

import numpy as np

NAMES = ("atomic", "reach", "grasp", "push", "open")  # Lift's local primitive indices
d = np.load(sys.argv[1])
T, N = d["needs"].shape
pick, first, reach_out = collections.Counter(), collections.Counter(), collections.Counter()
opening = collections.defaultdict(list)
height = collections.defaultdict(list)  # EE site above the cube centre at the reach's start
for e in range(N):
  n_held, cur, start_held, w0 = 0, None, False, 1.0
  for t in range(T):
    if d["needs"][t, e]:
      cur = int(np.argmax(d["a"][t, e, :5]))
      start_held = t > 0 and bool(d["grasped"][t - 1, e])
      w0 = d["width"][t - 1, e] if t > 0 else 1.0
      dz0 = d["ee"][t - 1, e, 2] - d["cube"][t - 1, e, 2] if t > 0 else np.nan
      if start_held:
        pick[NAMES[cur]] += 1
        n_held += 1
        if n_held == 1:
          first[NAMES[cur]] += 1
    success = d["succ"][t, e] > 0.5
    if cur == 1 and start_held and (success or d["done"][t, e]):
      out = "success" if success else ("held" if d["grasped"][t, e] else "dropped")
      reach_out[out] += 1
      opening[out].append(w0)
      height[out].append(dz0)
    if success or d["epdone"][t, e]:
      break
print("picks with the cube held, before success:", dict(pick))
print("first pick after the first hold:", dict(first))
print("reach started while holding ends:", dict(reach_out))
for k, v in opening.items():
  print(
    f"  {k}: at the reach's start, finger opening {np.mean(v):.2f} +- {np.std(v):.2f}, EE site "
    f"{100 * np.mean(height[k]):.1f} +- {100 * np.std(height[k]):.1f} cm above the cube centre"
  )
