"""Trajectory analysis: the paper's observables from sampled runs (sections 3.1, 3.2, 3.4).

Modules (each tested on synthetic trajectories in ``tests/test_analysis_*.py``):

* :mod:`~sdrepro.analysis.trajectory`: the :class:`Trajectory` input format,
  Lees–Edwards minimum images and unwrapping;
* :mod:`~sdrepro.analysis.timeseries`: equilibration time, time averages with
  the sub-average error (:func:`~sdrepro.analysis.timeseries.block_average_detail`, which the observers use),
  two-state segmentation;
* :mod:`~sdrepro.analysis.microstructure`: g(y), between-layer fraction, L1
  distances, order/disorder intermittency, near-contact orientation (G1-G4);
* :mod:`~sdrepro.analysis.onset`: onset of disorder, return to order, "ends
  ordered" from eta(t) (O1-O7);
* :mod:`~sdrepro.analysis.doublets`: doublet detection and tracking, Delta y_D,
  90-degree rotation strain (O8);
* :mod:`~sdrepro.analysis.growth`: exponential fits, growth window, saturation,
  rate comparisons (D1-D4, Z5);
* :mod:`~sdrepro.analysis.fourier`: cross-stream spectra over the eq. (9)
  windows (F1-F3);
* :mod:`~sdrepro.analysis.plots`: configuration (3 x 3 cells, doublets
  shaded), g(y) and eta(t) panels for the figure scripts.

The evaluators that turn these observables into verdicts on the claims sit beside
:mod:`sdrepro.validation`, in :mod:`sdrepro.evaluate`: this package imports neither
the validation layer nor the engine.

Units: lengths in radii a, time in strain units (time = strain), flow
``u = (y, 0, 0)``.
"""
from sdrepro.analysis.trajectory import Trajectory, minimum_image, unwrap_positions

__all__ = ["Trajectory", "minimum_image", "unwrap_positions"]
