"""The plots are real PNG images of a sensible size, written atomically."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np

from kfdqn.metrics import plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_png(path):
    assert path.read_bytes()[:8] == PNG_MAGIC
    pixels = mpimg.imread(path)
    assert pixels.ndim == 3 and pixels.shape[0] > 200 and pixels.shape[1] > 200
    # Not a blank canvas: the drawing has more than one colour.
    assert np.unique(pixels.reshape(-1, pixels.shape[2]), axis=0).shape[0] > 5
    assert not list(path.parent.glob(".*.png")), "temp files left behind"


def test_moving_average_plot_with_seed_bands(tmp_path):
    rng = np.random.default_rng(0)
    returns = {"kfdqn": [rng.uniform(100, 200, 80) for _ in range(3)],
               "dqn": [rng.uniform(0, 200, 80) for _ in range(3)]}
    assert_png(plots.plot_moving_average(returns, tmp_path / "ma.png", hline=200))


def test_values_plot_with_a_missing_seed(tmp_path):
    path = plots.plot_values({"kfdqn": [250, 260, None], "dqn": [300, 320, 310]},
                             tmp_path / "eff.png", title="Episodes to 50,000",
                             ylabel="episodes")
    assert_png(path)


def test_values_plot_with_all_missing(tmp_path):
    assert_png(plots.plot_values({"dqn": [None, None]}, tmp_path / "none.png", title="x",
                                 ylabel="y"))


def test_bands_plot(tmp_path):
    shares = {"kfdqn": {"<100": [0.1, 0.0], "100–199": [0.2, 0.1], "=200": [0.7, 0.9]},
              "dqn": {"<100": [0.5, 0.4], "100–199": [0.3, 0.3], "=200": [0.2, 0.3]}}
    assert_png(plots.plot_bands(shares, tmp_path / "bands.png"))


def test_success_rate_plot(tmp_path):
    flags = {"kfdqn": [[False] * 10 + [True] * 50, [True] * 60]}
    assert_png(plots.plot_success_rate(flags, tmp_path / "sr.png", window=10, target=0.75))
