"""
Friction forces of a three-fingered grasp, by screw theory and a biorthogonal basis.

The math core (this package's root) needs numpy only; the ROS 2 node lives in
:mod:`grasp_friction_node.node`. Method: D. P. Chevallier and S. Payandeh, "On Computing
the Friction Forces Associated with Three-Fingered Grasp".
"""

from .decomposition import decompose, Grasp, GraspStatus, SINGULARITY_TOLERANCE
from .errors import GraspError, SingularGraspError
from .grip import GripResult, min_normal_forces

__all__ = ['decompose', 'Grasp', 'GraspError', 'GraspStatus', 'GripResult', 'min_normal_forces',
           'SINGULARITY_TOLERANCE', 'SingularGraspError']
