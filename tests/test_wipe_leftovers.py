"""experiments.wipe_leftovers: the markers a Wipe policy leaves, grouped and located."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from experiments import wipe_leftovers


def test_two_far_clusters_are_two_groups_with_the_centroid_between_them():
  # Markers 0, 1 at x = 0, 0.01 and 148, 149 at x = 0.20, 0.21 (y = 0): the centroid is at
  # x = 0.105, 9.5 cm from the nearest marker left, off a 4 cm footprint; all four lie in the
  # path's first or last tenth; the pad at x = 0.30 is 9 cm from the nearest.
  markers = np.zeros((150, 3))
  markers[[0, 1, 148, 149], 0] = [0.0, 0.01, 0.20, 0.21]
  alive = np.zeros(150)
  alive[[0, 1, 148, 149]] = 1.0
  row = wipe_leftovers.episode_leftovers(alive, markers, np.array([0.30, 0.0, 0.8]), 0.04)
  assert row["left"] == 4
  assert row["groups"] == 2
  assert row["centroid_gap"] == pytest.approx(0.095)
  assert row["tool_gap"] == pytest.approx(0.09)
  assert row["at_path_ends"] == 1.0
  s = wipe_leftovers.summarize([row], 0.04)
  assert s["centroid_off_stain"] == 1.0 and s["multi_group"] == 1.0


def test_a_chain_is_one_group_and_its_centroid_on_the_stain():
  # Five markers 3 cm apart in the middle of the path: single linkage at 4 cm joins them (the
  # ends are 12 cm apart), and the centroid is the middle marker itself.
  markers = np.zeros((150, 3))
  idx = np.arange(70, 75)
  markers[idx, 1] = 0.03 * np.arange(5)
  alive = np.zeros(150)
  alive[idx] = 1.0
  row = wipe_leftovers.episode_leftovers(alive, markers, markers[72], 0.04)
  assert row["groups"] == 1
  assert row["centroid_gap"] == pytest.approx(0.0, abs=1e-12)
  assert row["tool_gap"] == pytest.approx(0.0, abs=1e-12)
  assert row["at_path_ends"] == 0.0
  assert wipe_leftovers.summarize([row], 0.04)["centroid_off_stain"] == 0.0


def test_nothing_left_is_no_row():
  assert (
    wipe_leftovers.episode_leftovers(np.zeros(150), np.zeros((150, 3)), np.zeros(3), 0.04) is None
  )
  assert wipe_leftovers.summarize([], 0.04) == {"failed": 0}


@settings(max_examples=50, deadline=None)
@given(
  hnp.arrays(np.float64, st.tuples(st.integers(1, 12), st.just(2)), elements=st.floats(-0.3, 0.3)),
  st.floats(0.005, 0.2),
)
def test_groups_are_the_connected_components_of_the_link_graph(points, link):
  labels = wipe_leftovers.leftover_groups(points, link)
  d = np.linalg.norm(points[:, None] - points[None], axis=-1)
  # Points closer than the link share a group, labels are 0..G-1, and each group is connected:
  # no split of a group leaves its two parts with every cross pair at least the link apart.
  assert np.all(labels[np.nonzero(d < link)[0]] == labels[np.nonzero(d < link)[1]])
  assert set(labels.tolist()) == set(range(labels.max() + 1))
  for g in range(labels.max() + 1):
    members = np.flatnonzero(labels == g)
    reached = {members[0]}
    frontier = [members[0]]
    while frontier:
      j = frontier.pop()
      for k in members[d[j, members] < link]:
        if k not in reached:
          reached.add(k)
          frontier.append(k)
    assert reached == set(members.tolist())


def test_calls_split_into_phases_at_the_markers_left_when_they_start():
  # One env, 6 control steps: a push over steps 0-2 (12 -> 8 left, touching at step 1), a
  # reach over 3-4 (8 left: late at late=10), then a push at step 5 past the episode's
  # length 5, which is cut. Heights in m above the table.
  trace = {
    "needs": np.array([[1, 0, 0, 1, 0, 1]]),
    "primitive": np.array([[2, 2, 2, 1, 1, 2]]),
    "left_before": np.array([[12, 12, 10, 8, 8, 8]]),
    "left_after": np.array([[12, 10, 8, 8, 8, 8]]),
    "contact": np.array([[0, 1, 0, 0, 0, 1]]),
    "aim_height": np.array([[0.002, 0, 0, 0.03, 0, 0]]),
    "aim_gap": np.array([[0.01, 0, 0, 0.2, 0, 0]]),
    "pad_height": np.array([[0.05, 0.0, 0.01, 0.04, 0.03, 0.0]]),
    "stiffness_z": np.array([[300.0, 300, 300, 900, 900, 50]]),
    "reward": np.array([[0, 0, 2.5, 0, -1.0, 0]]),
  }
  rows = wipe_leftovers.call_phases(trace, np.array([5]), late=10)
  assert rows == [
    {"primitive": 2, "phase": "early", "touched": True, "aim_height": 0.002, "aim_gap": 0.01,
     "lowest_pad": 0.0, "wiped": 4.0, "stiffness_z": 300.0, "reward": 2.5},
    {"primitive": 1, "phase": "late", "touched": False, "aim_height": 0.03, "aim_gap": 0.2,
     "lowest_pad": 0.03, "wiped": 0.0, "stiffness_z": 900.0, "reward": -1.0},
  ]  # fmt: skip
  table = wipe_leftovers.phase_table(rows, ("atomic", "reach", "push"))
  assert [(r["phase"], r["primitive"], r["calls"]) for r in table] == [
    ("early", "push", 1),
    ("late", "reach", 1),
  ]
  assert table[0]["touched"] == 1.0 and table[0]["wiped_per_call"] == 4.0
  assert table[0]["reward_touched"] == 2.5 and np.isnan(table[0]["reward_untouched"])
  assert table[1]["reward_untouched"] == -1.0


@pytest.mark.parametrize(
  "argv, message",
  [
    (["--episodes", "0"], "--episodes"),
    (["--late", "-1"], "--late"),
    (["--at-centroid"], "--press-late"),
  ],
)
def test_bad_input_is_a_clear_error(tmp_path, capsys, argv, message):
  # Flags are checked before any run is read; a folder with no run says so (no traceback).
  assert wipe_leftovers.main([str(tmp_path), *argv]) == 2
  assert message in capsys.readouterr().err


def test_a_folder_without_a_run_is_a_clear_error(tmp_path, capsys):
  assert wipe_leftovers.main([str(tmp_path / "nowhere")]) == 2
  assert "wipe_leftovers: error:" in capsys.readouterr().err
