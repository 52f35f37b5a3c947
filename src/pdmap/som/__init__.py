"""The map: the self-organizing map of section 2.2 (equations 5-8) and what it is made of.

* :mod:`pdmap.som.estimator`: :class:`SOM`, the estimator (training, prediction, state);
* :mod:`pdmap.som.grid`: lattices of any dimension and the neighbourhood of equation 6;
* :mod:`pdmap.som.dimension`: the data's intrinsic dimension, for :meth:`SOM.for_data`;
* :mod:`pdmap.som.training`: the schedule of equation 8 and the training epochs;
* :mod:`pdmap.som.kernels`: the compiled training loops (equations 5-8) and batch epochs;
* :mod:`pdmap.som.reference`: equations 5-8 in plain NumPy, the same weights as the kernels;
* :mod:`pdmap.som.init`: where training starts (principal components, samples, given);
* :mod:`pdmap.som.local_linear`: partial-vector prediction from the codebook;
* :mod:`pdmap.som.smoothing`: the thin-plate smoothing of the codebook the read-out uses;
* :mod:`pdmap.som.quality`: U-matrix, quantization and topographic error;
* :mod:`pdmap.som.files`: map files (``.npz``, no pickle, versioned).
"""

from pdmap.errors import OutsideMapWarning
from pdmap.som.estimator import SOM, SUPPORT_ROWS
from pdmap.som.grid import Lattice
from pdmap.som.prediction import COMPLETION_METHODS, ON_OUTSIDE
from pdmap.som.training import FINAL_GAP, schedule, snapshots, time_constant_for, training_curve

__all__ = [
    "COMPLETION_METHODS",
    "FINAL_GAP",
    "ON_OUTSIDE",
    "SOM",
    "SUPPORT_ROWS",
    "Lattice",
    "OutsideMapWarning",
    "schedule",
    "snapshots",
    "time_constant_for",
    "training_curve",
]
