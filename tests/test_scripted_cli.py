"""`python -m experiments.scripted --stiffness / --grasp-aim-error`: the checks on their values,
and the aimed-off grasp's targets."""

from __future__ import annotations

import argparse

import pytest
from hypothesis import given
from hypothesis import strategies as st

from experiments import scripted

positive = st.floats(min_value=1e-3, max_value=1e4, allow_nan=False)


@given(st.tuples(positive, positive, positive, positive))
def test_four_positive_numbers_parse_to_the_stiffness_tuple(k):
  text = ",".join(repr(v) for v in k)
  assert scripted._stiffness(text) == k


@pytest.mark.parametrize(
  "text",
  ["150", "1,2,3", "1,2,3,4,5", "a,b,c,d", "150,150,0,150", "-1,2,3,4", "nan,1,1,1", "inf,1,1,1"],
)
def test_anything_but_four_positive_numbers_is_refused(text):
  with pytest.raises(argparse.ArgumentTypeError, match="KX,KY,KZ,KPSI"):
    scripted._stiffness(text)


def test_a_stiffness_for_a_method_without_a_stiffness_action_is_refused_at_once(capsys):
  # MAPLE's controller has a fixed stiffness: the option would be ignored silently.
  with pytest.raises(SystemExit) as exit_info:
    scripted.main(["--task", "lift", "--method", "maple", "--stiffness", "60,60,60,150"])
  assert exit_info.value.code == 2
  assert "stiffness action" in capsys.readouterr().err


@pytest.mark.parametrize("error", ["-0.01", "0.2", "nan"])
def test_a_grasp_aim_error_outside_0_to_20_cm_is_refused_at_once(error, capsys):
  with pytest.raises(SystemExit) as exit_info:
    scripted.main(["--task", "lift", "--grasp-aim-error", error])
  assert exit_info.value.code == 2
  assert "--grasp-aim-error must be in [0, 0.2) m" in capsys.readouterr().err


def test_an_aimed_off_grasp_moves_only_the_targets_x_and_y():
  import numpy as np

  from impjax.scripted import Call

  call = Call("grasp", lambda env, states: np.array([[0.1, 0.2, 0.8, 0.5], [0.0, 0.0, 0.9, 0.0]]))
  offset = np.array([[0.01, 0.0], [0.0, -0.02]])
  shifted = scripted._aimed_off(call, offset).params(None, None)
  np.testing.assert_allclose(shifted, [[0.11, 0.2, 0.8, 0.5], [0.0, -0.02, 0.9, 0.0]])
  np.testing.assert_allclose(call.params(None, None)[0], [0.1, 0.2, 0.8, 0.5])  # not mutated


def test_a_stiffness_outside_the_controllers_range_is_refused_not_clipped(capsys):
  # encode() clips to [k_min, k_max] (10, 300): 1000 would silently run at 300.
  with pytest.raises(SystemExit) as exit_info:
    scripted.main(["--task", "lift", "--stiffness", "1000,150,150,150"])
  assert exit_info.value.code == 2
  assert "within the controller's [10, 300] 1/s^2, got 1000,150,150,150" in capsys.readouterr().err
