# Parameters of grasp_friction_node, every one with its default.
# Units are SI (N, m, s, Hz). docs/node.md describes each in full.
# Use: grasp_friction_node --ros-args --params-file config/params.yaml
grasp_friction_node:
  ros__parameters:
    # Static friction coefficient mu [1]: one value for every finger, or three in
    # contact order, e.g. [0.5, 0.6, 0.5]. Each in (0, 10].
    friction_coefficient: [0.5]
    # Forces are planned for mu / safety_factor [1], in [1, 100].
    safety_factor: 1.0
    # Lower bound on every normal force [N], in [0, 1e6].
    min_normal_force: 0.0
    # Upper bound on every normal force [N], in (0, 1e6], > min_normal_force.
    max_normal_force: 100.0
    # What the solver minimises over the normal forces.
    objective: sum
    # Message type on 'contacts' (fixed at start-up): pose_array (geometry_msgs/PoseArray,
    # the pose's z axis is the normal) or point_cloud2 (sensor_msgs/PointCloud2 with
    # x y z normal_x normal_y normal_z).
    contacts_type: pose_array
    # true if the contact normals point into the object; false flips them.
    normals_point_into_object: true
    # Largest stamp difference between the paired contacts and wrench [s], in [0, 3600].
    # Contacts stamped 0 are static and pair with any wrench.
    stamp_tolerance: 0.05
    # Published when no forces satisfy every friction cone: best_effort (the solver's
    # best-effort forces), max_force (every finger at max_normal_force) or none.
    on_infeasible: best_effort
    # Input QoS (fixed at start-up): reliable (KEEP_LAST qos_depth) or sensor_data
    # (best effort, depth 5). Outputs are always reliable.
    qos: reliable
    # History depth of the reliable input QoS and of the outputs [messages], in [1, 1000].
    qos_depth: 100
    # Publish friction cones and force arrows on 'markers' (visualization_msgs/MarkerArray).
    publish_markers: true
    # Most marker arrays per second [Hz], in (0, 1000]; the latest answer is drawn.
    markers_rate: 10.0
    # Arrow length and cone height per newton of force [m/N], in (0, 10].
    marker_force_scale: 0.01
    # Rate of the status on /diagnostics [Hz], in [0.1, 100].
    diagnostics_rate: 1.0
    # Three names in contact order labelling the layout of 'normal_forces'; use the
    # 'joints' of the effort controller that receives them.
    joint_names: [finger_1, finger_2, finger_3]
