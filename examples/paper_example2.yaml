# The paper's Example 2 (Chevallier and Payandeh): a unit cylinder (axis z) held by
# three fingers 120 degrees apart in the plane z = 0, normals pointing to the axis,
# loaded by its weight along the axis.
#
# Units: the paper states its load in lbf (and the radius is 1); this package is SI,
# so the same numbers are read here as N and m. Every result scales with them.
#
# The tangent planes are parallel to the axis, so they meet at a point at infinity
# (the paper's special case); the decomposition handles it in homogeneous form.
#
# mu and the force limits are not in the paper: they are our choice. With mu = 0.5 each
# finger carries a third of the weight by friction: N_i = (10/3) / 0.5 = 6.67 N.
#
#   grasp-friction solve examples/paper_example2.yaml [--json]

description: "Paper, Example 2: unit cylinder, three radial contacts, weight along the axis"
frame_id: object

# Contact points [m]: (1, 0, 0), (-1/2, sqrt(3)/2, 0), (-1/2, -sqrt(3)/2, 0).
points:
  - [1.0, 0.0, 0.0]
  - [-0.5, 0.8660254037844386, 0.0]
  - [-0.5, -0.8660254037844386, 0.0]

# Inward radial normals, -p_i.
normals:
  - [-1.0, 0.0, 0.0]
  - [0.5, -0.8660254037844386, 0.0]
  - [0.5, 0.8660254037844386, 0.0]

# External wrench on the object, (force; moment about the frame origin) [N, N m]:
# the weight, 10 along -z through the origin.
load: [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]

# Coulomb friction coefficient: one value, or one per finger.
mu: 0.5
# Solver limits (the node's parameters of the same names).
safety_factor: 1.0   # friction must satisfy |F_i| <= mu_i N_i / safety_factor
min_force: 0.0       # lower bound on each normal force [N]
max_force: 100.0     # upper bound on each normal force [N]
