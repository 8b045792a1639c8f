"""The collisional drag model of shaped intruders: shapes, functionals of their lower boundary,
drag, torque and rotational stability, the B0 fit and the paper's shape series (SI units)."""

from .shapes import rotate, Segment, EllipseArc, Curve, LowerPart, lower_parts, eval_lower, Shape, Circle, Ogive, triangle_nose_area, Triangle, ConvexPolygon, Profile, BRONZE_AREAL_DENSITY, PAPER_TIP_RADIUS
from .functionals import I_functional, J_functional, dJ_dtheta, ogive_I, profile_functionals, B0_DEFAULT, H_INF_DEFAULT, METHODS, APPROXIMATIONS
from .model import TipDrag, Drag, Stability, CollisionalModel, ShapeReport, triangle_family, max_triangle_slope, CriticalSlope, critical_slope, poncelet_law, ImpactPrediction, predict_impact
from .fit import B0Fit, fit_B0
from .series import paper_intruders, SeriesResult, paper_series, CIRCLE_DIAMETERS, OGIVE_WIDTH, OGIVE_ASPECTS, TRIANGLE_SLOPES, QUOTED_CIRCLE_SLOPE, QUOTED_S1_SIDES

__all__ = ['APPROXIMATIONS', 'B0Fit', 'B0_DEFAULT', 'BRONZE_AREAL_DENSITY', 'CIRCLE_DIAMETERS', 'Circle', 'CollisionalModel', 'ConvexPolygon', 'CriticalSlope', 'Curve', 'Drag', 'EllipseArc', 'H_INF_DEFAULT', 'I_functional', 'ImpactPrediction', 'J_functional', 'LowerPart', 'METHODS', 'OGIVE_ASPECTS', 'OGIVE_WIDTH', 'Ogive', 'PAPER_TIP_RADIUS', 'Profile', 'QUOTED_CIRCLE_SLOPE', 'QUOTED_S1_SIDES', 'Segment', 'SeriesResult', 'Shape', 'ShapeReport', 'Stability', 'TRIANGLE_SLOPES', 'TipDrag', 'Triangle', 'critical_slope', 'dJ_dtheta', 'eval_lower', 'fit_B0', 'lower_parts', 'max_triangle_slope', 'ogive_I', 'paper_intruders', 'paper_series', 'poncelet_law', 'predict_impact', 'profile_functionals', 'rotate', 'triangle_family', 'triangle_nose_area']
