"""Pictures that explain themselves: a legend for what is drawn, robots clipped to the view."""

from pathlib import Path

import numpy as np

from grasp_bmi_ros.planner import load_problem, plan
from grasp_bmi_ros.plotting import _clipped_segment, _legend

CONFIG = Path(__file__).resolve().parent.parent / "config"


def test_a_grasp_picture_names_its_colours_and_the_push_direction():
    problem = load_problem(CONFIG / "sphere.yaml")
    labels = [h.get_label() for h in _legend(problem, plan(problem))]
    assert labels == ["object", "contact point", "friction cone",
                      "finger's push on the object (-force)"]


def test_a_no_grasp_picture_has_no_grasp_legend():
    problem = load_problem(CONFIG / "two_contacts.yaml")
    assert _legend(problem, plan(problem)) == []


def test_segments_are_clipped_to_the_view_cube():
    centre, half = np.zeros(3), 1.0
    inside = _clipped_segment(np.array([[-3.0, 0.0, 0.0], [3.0, 0.0, 0.0]]), centre, half)
    assert np.allclose(inside, [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert _clipped_segment(np.array([[2.0, 2.0, 0.0], [3.0, 2.0, 0.0]]), centre, half) is None


def test_reachability_pictures_leave_out_empty_classes_and_mark_five_sdp_calls(monkeypatch):
    from types import SimpleNamespace

    from matplotlib.figure import Figure

    from grasp_bmi_ros.planner import reachability

    figures = []
    monkeypatch.setattr(Figure, "savefig", lambda figure, path, **_: figures.append(figure))
    targets = np.random.default_rng(0).uniform(-0.3, 0.3, (200, 3))
    reach = SimpleNamespace(targets=targets, statuses=["converged"] * 150 + ["infeasible"] * 50,
                            sdp_calls=np.arange(200) % 9 + 1)
    job = SimpleNamespace(box_center=(0.0, 0.0, 0.0), box_size=0.6)
    reachability._plot_scatter(reach, job, "scatter.png")
    reachability._plot_histogram(reach, "histogram.png")
    scatter, histogram = (figure.axes[0] for figure in figures)
    labels = [text.get_text() for text in scatter.get_legend().get_texts()]
    assert labels == ["converged (150)", "infeasible (50)", "robot base"]  # no "(0)" entry
    assert any(line.get_xdata()[0] == 5.5 for line in histogram.get_lines())
    assert all(float(tick).is_integer() for tick in histogram.get_xticks())
