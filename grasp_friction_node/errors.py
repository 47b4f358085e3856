"""Exceptions raised by the library for bad input and singular grasps."""


class GraspError(ValueError):
    """
    Bad input: wrong shape, non-finite value, zero normal, degenerate contacts.

    The message names the offending argument and what was wrong with it.
    """


class SingularGraspError(GraspError):
    """
    Theorem 1's condition fails: the decomposition is not unique.

    Raised when the point ``p`` where the three tangent planes meet lies in
    the plane of the contacts (within the singularity tolerance), or when the
    planes do not meet in a single point. The message quotes the measured
    margin and the threshold.
    """
