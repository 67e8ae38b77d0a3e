# Every parameter of abstraction_node at its default; written by
# tools/write_parameters.py from ib_abstraction_ros/ros/parameters.py.
# ros2 run ib_abstraction_ros abstraction_node --ros-args --params-file <this file>
ib_abstraction:
  ros__parameters:
    # finite, >= 0
    D: 3.0
    # one of: rate, relevance, leaves
    budget_mode: 'rate'
    # >= 1
    max_leaves: 1000
    # finite, >= 0
    D_hat: 0.1
    # one of: probability, ignore
    unknown_policy: 'probability'
    # in [0, 1]
    unknown_probability: 0.5
    # finite, > 0
    time_limit: 10.0
    # finite, >= 0
    mip_rel_gap: 1.0e-06
    # one of: milp, milp-full, qtree, relaxation, greedy
    method: 'milp'
    # >= 1
    workers: 2
    # in [0, 1)
    stability: 0.0
    # >= 1
    max_cells: 67108864
    # true or false
    publish_borders: false
    # >= 1
    markers_max_leaves: 200000
    # each finite, >= 0
    budgets: []
    # empty, or one distinct ROS name token per budget
    budget_names: []
    # one of: uniform, focus
    prior: 'uniform'
    # finite, > 0
    focus_sigma: 5.0
    # finite, >= 0
    focus_floor: 0.01
    # finite, >= 0
    focus_resolve_distance: 1.0
    # in 1..100
    plan_lethal: 65
    # true or false
    plan_allow_unknown: false
    # finite, >= 0
    plan_occupancy_weight: 1.0
    # 'none' or one of: floorplan, slam, terrain
    default_map: 'none'
    # finite, >= 0
    default_map_delay: 2.0
