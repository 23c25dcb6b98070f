# The robot's one parameter file, for every balbot node:
#   ros2 run balbot_sim sim_node --ros-args --params-file config/balbot.yaml
# "/**" reaches every node; "/**/<node>" only that node, in any namespace.
/**:
  ros__parameters:
    # A parameter set shipped in balbot_model (paper_a1, mr_struggles_v1_1,
    # simulink_a2) or a path to a parameter YAML (e.g. one from calibrate).
    parameter_set: mr_struggles_v1_1
