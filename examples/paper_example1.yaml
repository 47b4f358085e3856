# The paper's Example 1 (Chevallier and Payandeh): three contacts on three mutually
# orthogonal faces, each normal along one axis.
#
# Units: the paper states its load in lbf (and leaves lengths unitless); this package
# is SI, so the same numbers are read here as N and m. Every result scales with them.
#
# The paper prints the load rounded, (-7.07, 0, -7.07; 0, 21.2, 0). It is exactly
#   10 * (-1/sqrt(2), 0, -1/sqrt(2); 0, 3/sqrt(2), 0),
# written below as the nearest doubles (5 sqrt(2) and 15 sqrt(2), correctly rounded).
#
# mu and the force limits are not in the paper: they are our choice. This grasp needs
# mu >= sqrt(5)/2 = 1.118 even with unlimited squeeze (1.200 within 100 N), so we take
# mu = 1.5 (rubber-like fingertips); it then holds with N = (22.8, 24.0, 3.05) N.
#
#   grasp-friction solve examples/paper_example1.yaml [--json]

description: "Paper, Example 1: contacts on three orthogonal faces"
frame_id: object

# Contact points [m], one row per finger, in the frame of the load.
points:
  - [0.0, 2.0, 5.0]
  - [2.0, 0.0, 4.0]
  - [2.0, 2.0, 0.0]

# Contact normals, pointing into the object (any non-zero length).
normals:
  - [1.0, 0.0, 0.0]
  - [0.0, 1.0, 0.0]
  - [0.0, 0.0, 1.0]

# External wrench on the object, (force; moment about the frame origin) [N, N m].
load: [-7.0710678118654755, 0.0, -7.0710678118654755, 0.0, 21.213203435596427, 0.0]

# Coulomb friction coefficient: one value, or one per finger.
mu: 1.5
# Solver limits (the node's parameters of the same names).
safety_factor: 1.0   # friction must satisfy |F_i| <= mu_i N_i / safety_factor
min_force: 0.0       # lower bound on each normal force [N]
max_force: 100.0     # upper bound on each normal force [N]
