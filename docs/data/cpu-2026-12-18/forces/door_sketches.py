"""Door records' max force against their sketch: ``python door_sketches.py`` (from this folder).

For every Door record's eval.json (100 episodes): the max force over successes, the share of
the sampled successful sequences that start with a grasp, and the most common sequence.
"""

import collections
import glob
import json
import os

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
pattern = (
  "learning-suite-tf/door-*",
  "learning-suite-w01/door-*",
  "learning-suite-ln/door-*",
  "learning-suite-unscored/**/door-*",
)
for pat in pattern:
  for run in sorted(glob.glob(os.path.join(DATA, pat), recursive=True)):
    with open(os.path.join(run, "eval.json")) as f:
      d = json.load(f)
    seqs = d["sample_sequences"]
    common = collections.Counter(" > ".join(s) for s in seqs).most_common(1)[0][0]
    grasp_first = sum(s[0] == "grasp" for s in seqs) / len(seqs)
    name = os.path.relpath(run, DATA)
    force = f"{d['max_force_mean']:4.0f} ± {d['max_force_std']:3.0f}"
    print(f"{name:52s} {force} N  grasp first {grasp_first:.2f}  {common}")
