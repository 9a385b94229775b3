"""The Q1 metric per iteration of an optimisation (Fig. 17, 20 and 23), with matplotlib."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402


def plot_q1_history(history, path, title="Q1 per iteration"):
    """Write a PNG of the SOS lower bound and the exact Q1 of each iteration's grasp.

    ``history`` is ``GraspResult.history``: one dict per iteration, the start first, with
    ``lower_bound`` and ``q1``.
    """
    iterations = range(len(history))
    figure, axes = plt.subplots(figsize=(6, 4))
    axes.plot(iterations, [entry["q1"] for entry in history], "o-", label="exact Q1 (qhull)")
    axes.plot(iterations, [entry["lower_bound"] for entry in history], "s--",
              label="SOS lower bound (28a)-(28b)")
    axes.set_xlabel("iteration")
    axes.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes.set_ylabel("Q1")
    axes.set_title(title)
    axes.grid(True, alpha=0.3)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
