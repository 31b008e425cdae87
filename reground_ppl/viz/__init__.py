"""Plot helpers for the notebooks (the last stage before the CLI: it may import every stage).

* :mod:`.common` — notebook set-up, ``[key]`` figures, colours, project files, recorded results.
* :mod:`.table` — the table from above with named anchors; Locate attention maps over the grid.
* :mod:`.posterior` — prior vs posterior bars, methods side by side, prior sweeps, what-if bars.
* :mod:`.queries` — what-if by Pyro conditioning, prior sweeps, importance error sweeps.
* :mod:`.inference` — error vs samples (log–log, 1/√S), time vs anchors, ESS and Pareto k̂.
* :mod:`.benchmark` — the relabelling benchmark by method, kind and distance.
* :mod:`.frames` — rendered frames, segmentation, anchors overlaid, label distributions.

Every function that draws returns its matplotlib figure; every figure has a title and labelled
axes, and a legend where it shows more than one series.
"""

from .benchmark import plot_benchmark, plot_by_distance, plot_by_kind, summarise
from .common import key, project_path, read_results, setup
from .frames import anchor_overlay, plot_frame_strip, plot_label_distributions, segmentation, show_image
from .inference import plot_diagnostics, plot_error_vs_samples, plot_time_vs_anchors, reference_rate
from .posterior import plot_methods, plot_prior_posterior, plot_prior_sweep, plot_what_if
from .queries import error_sweep, prior_sweep, what_if, with_prior
from .table import LocateMap, describe_ref, draw_locate, draw_scene, locate_maps

__all__ = [
    "setup", "key", "project_path", "read_results",
    "draw_scene", "draw_locate", "locate_maps", "LocateMap", "describe_ref",
    "plot_prior_posterior", "plot_methods", "plot_prior_sweep", "plot_what_if",
    "what_if", "with_prior", "prior_sweep", "error_sweep",
    "plot_error_vs_samples", "plot_time_vs_anchors", "plot_diagnostics", "reference_rate",
    "plot_benchmark", "plot_by_kind", "plot_by_distance", "summarise",
    "show_image", "anchor_overlay", "segmentation", "plot_label_distributions", "plot_frame_strip",
]
