"""One suite-style run of seed 3: ``python run_s3.py TASK METHOD`` (resumes if interrupted)."""

import sys

from impjax import suite

task, method = sys.argv[1], sys.argv[2]
run = suite.SuiteRun(task, method, 3, 32, 1_000_000, "cpu", {})
print(suite.train_and_evaluate(run, f"/work/runs/suite-cpu-s3/{run.name}", progress=False))
