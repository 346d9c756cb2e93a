"""Tracking layer: measurements, Kalman filters, association, track management (DESIGN §4).

Implements the paper's intermediate timescale q ("Tracking and Classification Layer",
Sec. "System Model"): detections from the physical layer become :class:`Measurement`
objects whose accuracies follow from the detection's SINR and the waveform and array
(:func:`measurement_from_detection`); a :class:`Tracker` (parts passed to its constructor)
turns them, one :meth:`Tracker.step` per dwell or epoch, into confirmed, classified
:class:`Track` objects. Metrics: :func:`nees`, :func:`nis`, :func:`ospa`, :func:`gospa`,
:func:`track_quality`, :func:`track_breaks`. See docs/tracking.md.

This package imports no other project package: ``sim`` translates detections into
measurements with plain numbers.
"""

from .association import GNNAssociator as GNNAssociator
from .classify import BayesClassifier as BayesClassifier
from .classify import TargetClass as TargetClass
from .classify import default_classes as default_classes
from .filters import ConvertedKF as ConvertedKF
from .filters import PolarEKF as PolarEKF
from .filters import unbiased_conversion as unbiased_conversion
from .management import MeasurementInitiator as MeasurementInitiator
from .management import TrackManagement as TrackManagement
from .measurement import Measurement as Measurement
from .measurement import array_beamwidth_rad as array_beamwidth_rad
from .measurement import azimuth_sigma_rad as azimuth_sigma_rad
from .measurement import measurement_from_detection as measurement_from_detection
from .measurement import range_rate_sigma_mps as range_rate_sigma_mps
from .measurement import range_sigma_m as range_sigma_m
from .metrics import GospaDecomposition as GospaDecomposition
from .metrics import TrackQuality as TrackQuality
from .metrics import chi2_band as chi2_band
from .metrics import gospa as gospa
from .metrics import gospa_decomposition as gospa_decomposition
from .metrics import nees as nees
from .metrics import nis as nis
from .metrics import ospa as ospa
from .metrics import track_breaks as track_breaks
from .metrics import track_quality as track_quality
from .models import ConstantVelocity as ConstantVelocity
from .models import ContinuousConstantVelocity as ContinuousConstantVelocity
from .models import NearlyConstantAcceleration as NearlyConstantAcceleration
from .tracker import Track as Track
from .tracker import Tracker as Tracker

MEASUREMENT_MODELS = {"polar-ekf": PolarEKF, "converted": ConvertedKF}
MOTION_MODELS = {
    "cv": ConstantVelocity,
    "cwna": ContinuousConstantVelocity,
    "nca": NearlyConstantAcceleration,
}
