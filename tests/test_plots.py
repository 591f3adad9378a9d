"""Plot helpers: axis labels that stay readable."""

from impjax import plots


def test_compact_count_labels():
  assert [plots.compact_count(v) for v in (0, 512, 1000, 250_000, 1_500_000, 3_000_000)] == [
    "0", "512", "1k", "250k", "1.5M", "3M",
  ]  # fmt: skip


def test_learning_curves_label_env_steps_compactly(tmp_path, monkeypatch):
  import matplotlib.pyplot as plt

  panels = {"wipe": {"imp-hrl": dict(x=[0, 150_000, 350_000], mean=[0, 0.2, 0.4], std=[0] * 3)}}
  seen = {}
  save = plots._save

  def keep_labels(fig, path):
    fig.canvas.draw()
    seen["labels"] = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    return save(fig, path)

  monkeypatch.setattr(plots, "_save", keep_labels)
  path = plots.learning_curves(panels, path=tmp_path / "c.png")
  assert path.read_bytes()[:4] == b"\x89PNG"
  assert any(label.endswith("k") for label in seen["labels"]), seen
  plt.close("all")
