"""Photoelastic images: synthetic films of runs, and the analysis of filmed (or synthetic) frames.

render     synthetic images of run-file snapshots (Flamant stress sum -> polariscope intensity)
frames     frames from a folder, a TIFF stack or a video; the Calibration (pixel size, frame rate)
track      the intruder's sub-pixel centre and angle, filtered z, v, a with errors
signals    summed intensity under the intruder; G^2 per grain, its calibration, space-time frames
invert     per-grain contact forces fitted to the fringe pattern
closed_loop  simulate -> render -> analyse -> compare with the simulation
"""

from .closed_loop import ClosedLoopResult, run_closed_loop
from .frames import Calibration, FrameStack, open_frames
from .invert import GrainFit, GrainProblem, invert_frame, invert_frames, invert_grain
from .render import Optics, Rendered, View, render_snapshot, view_for
from .shapes import Outline
from .signals import (G2Calibration, IntensitySignal, calibrate_g2, g2_spacetime_frames, grain_g2,
                      intensity_signal)
from .stress import delta_sigma
from .track import Track, track

__all__ = ["ClosedLoopResult", "run_closed_loop", "Calibration", "FrameStack", "open_frames",
           "GrainFit", "GrainProblem", "invert_frame", "invert_frames", "invert_grain", "Optics",
           "Rendered", "View", "render_snapshot", "view_for", "Outline", "G2Calibration",
           "IntensitySignal", "calibrate_g2", "g2_spacetime_frames", "grain_g2",
           "intensity_signal", "delta_sigma", "Track", "track"]
