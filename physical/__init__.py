"""Physical layer: space-time clutter, adaptive weights, detectors (paper Sec. V, DESIGN §3).

Implements the fast timescale of the paper's Sec. "Radar-Jammer Interaction": Ward-model
airborne clutter (MIT LL TR-1015), barrage jammers and thermal noise; optimal and adaptive
SINR, always with the interference-plus-noise covariance R_u; SMI, loaded and low-rank
adaptive processing from K training cells; ANMF/ACE, Kelly's GLRT, AMF and the paper's
LR-ANMF detector with closed-form or calibrated thresholds; an intercept receiver's one-way
view of the radar's pulses (:mod:`physical.intercept`). See docs/physical.md.

Conventions: snapshots have length NM, pulse-major with the element index fastest
(``v = b(omega) kron a(vartheta)``); powers are normalised to the thermal noise per element
per pulse; ``sample_covariance`` returns R_hat = S/K; ``C_MPS`` is the speed of light (m/s,
``scipy.constants.c``) for every layer.
"""

from .adaptive import brennan_rank as brennan_rank
from .adaptive import clutter_subspace as clutter_subspace
from .adaptive import estimate_rank as estimate_rank
from .adaptive import low_rank_weights as low_rank_weights
from .adaptive import marchenko_pastur_edge as marchenko_pastur_edge
from .adaptive import sample_covariance as sample_covariance
from .adaptive import smi_weights as smi_weights
from .config import C_MPS as C_MPS
from .config import ArrayConfig as ArrayConfig
from .config import ClutterConfig as ClutterConfig
from .config import JammerConfig as JammerConfig
from .config import PlatformConfig as PlatformConfig
from .config import Scene as Scene
from .config import WaveformConfig as WaveformConfig
from .contaminated import ContaminatedDraw as ContaminatedDraw
from .contaminated import ContaminatedDraws as ContaminatedDraws
from .contaminated import bartlett_wishart_factor as bartlett_wishart_factor
from .contaminated import cells_complement_factor as cells_complement_factor
from .contaminated import contaminated_draw as contaminated_draw
from .contaminated import contaminated_draws as contaminated_draws
from .covariance import CachedCovariance as CachedCovariance
from .covariance import ClutterPatches as ClutterPatches
from .covariance import CovarianceCache as CovarianceCache
from .covariance import clear_shared_covariances as clear_shared_covariances
from .covariance import clutter_covariance as clutter_covariance
from .covariance import clutter_patches as clutter_patches
from .covariance import icm_taper as icm_taper
from .covariance import interference_covariance as interference_covariance
from .covariance import jammer_covariance as jammer_covariance
from .covariance import look_spatial_frequency as look_spatial_frequency
from .covariance import pattern_gain as pattern_gain
from .covariance import radar_constant as radar_constant
from .data import CPIData as CPIData
from .data import TargetConfig as TargetConfig
from .data import gaussian_snapshots as gaussian_snapshots
from .data import simulate_cpi as simulate_cpi
from .detect import amf as amf
from .detect import anmf as anmf
from .detect import kelly_glrt as kelly_glrt
from .detect import lr_anmf as lr_anmf
from .epoch import SINR_METHODS as SINR_METHODS
from .epoch import TargetSINR as TargetSINR
from .epoch import asymptotic_rank as asymptotic_rank
from .epoch import target_sinr as target_sinr
from .intercept import PulseDescriptors as PulseDescriptors
from .intercept import ReceiverConfig as ReceiverConfig
from .intercept import descriptor_std as descriptor_std
from .intercept import intercept_pulses as intercept_pulses
from .intercept import intercepted_power_w as intercepted_power_w
from .intercept import receiver_noise_w as receiver_noise_w
from .intercept import transmit_gain as transmit_gain
from .process import CPIResult as CPIResult
from .process import Detection as Detection
from .process import process_cpi as process_cpi
from .process import training_window as training_window
from .shortcut import detector_statistic_draw as detector_statistic_draw
from .sinr import adaptive_sinr as adaptive_sinr
from .sinr import optimal_sinr as optimal_sinr
from .sinr import sinr_loss as sinr_loss
from .sinr import smi_loss_draw as smi_loss_draw
from .sinr import smi_loss_mean as smi_loss_mean
from .sinr import swerling_amplitudes as swerling_amplitudes
from .sinr import target_snr as target_snr
from .spectrum import SPECTRUM_METHODS as SPECTRUM_METHODS
from .spectrum import AngleDopplerSpectrum as AngleDopplerSpectrum
from .spectrum import angle_doppler_spectrum as angle_doppler_spectrum
from .steering import beamwidth_rad as beamwidth_rad
from .steering import clutter_doppler as clutter_doppler
from .steering import main_lobe_halfwidth as main_lobe_halfwidth
from .steering import radial_velocity_to_doppler as radial_velocity_to_doppler
from .steering import spatial_frequency as spatial_frequency
from .steering import steering_vector as steering_vector
from .texture import TEXTURED_ADAPTIVE as TEXTURED_ADAPTIVE
from .texture import textured_cells as textured_cells
from .texture import textured_draw as textured_draw
from .threshold import CalibratedThreshold as CalibratedThreshold
from .threshold import cached_detection_threshold as cached_detection_threshold
from .threshold import calibrate_threshold as calibrate_threshold
from .threshold import detection_threshold as detection_threshold
from .threshold import false_alarm_probability as false_alarm_probability
from .window import WindowOutcome as WindowOutcome
from .window import WindowTarget as WindowTarget
from .window import clutter_split as clutter_split
from .window import process_window as process_window
from .window import window_bins as window_bins

#: scenario-file names of the detectors -> their functions (all take x, R_hat, V; kelly also K)
DETECTORS = {"anmf": anmf, "amf": amf, "kelly": kelly_glrt, "lr-anmf": lr_anmf}
