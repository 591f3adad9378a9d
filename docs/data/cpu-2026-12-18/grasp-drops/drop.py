"""The first reaches that drop a held cube in a trace.py output, step by step:
``python drop.py OUT.npz [MAX]`` (EE site, cube centre, grasp flag, finger opening)."""

import sys

import numpy as np

REACH = 1  # Lift's local index of reach (skills: atomic, reach, grasp, push, open)
d = np.load(sys.argv[1])
limit = int(sys.argv[2]) if len(sys.argv) > 2 else 3
T, N = d["needs"].shape
shown = 0
for e in range(N):
  cur, t0, held0 = None, 0, False
  for t in range(T):
    if d["needs"][t, e]:
      cur, t0 = int(np.argmax(d["a"][t, e, :5])), t
      held0 = t > 0 and bool(d["grasped"][t - 1, e])
    dropped = d["done"][t, e] and cur == REACH and held0 and not d["grasped"][t, e]
    if dropped and shown < limit:
      shown += 1
      print("env", e, "reach params", d["a"][t0, e, 5:].round(2))
      for s in range(max(0, t0 - 6), t + 1):
        print(
          f"  t{s:3d} {'reach' if s >= t0 else 'grasp'} ee {d['ee'][s, e].round(3)} "
          f"cube {d['cube'][s, e].round(3)} grasped {int(d['grasped'][s, e])} "
          f"opening {d['width'][s, e]:.2f}"
        )
    if d["epdone"][t, e]:
      break
