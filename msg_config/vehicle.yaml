# Four corners of one car (launch/vehicle.launch.py): four suspension_node processes in the
# namespaces /front_left, /front_right, /rear_left, /rear_right.
#
# Which section applies (rclpy's rule, and tire-start's --params): every key that matches the
# node's fully qualified name, in file order, a later one overriding an earlier one. `/**` matches
# every node, so it holds what the corners share; `/front_left/suspension_node` only that corner.
# The command-line tools read one corner as `--params vehicle.yaml:/front_left/suspension_node`.
#
# Numbers are written the way YAML 1.1 (PyYAML, `ros2 param load`) reads floats: a dot and a signed
# exponent (1.7e+6, not 1.7e6).
/**:
  ros__parameters:
    # Seed paper, Table 2 (Toyota Hilux, 265/70R16, after 10 h parked at -30 degC), for every corner.
    # The seed measured one quarter car; front/rear differences (axle loads, springs) are not in the
    # source, so none are invented here: put a corner's own values in its section below.
    wheel_mass: 25.0                # m1, kg (Table 2)
    body_mass: 700.0                # m2, kg per wheel (Table 2)
    tire_stiffness: 1.7e+6          # c1, N/m (Table 2)
    suspension_stiffness: 2.2e+4    # c2, N/m (Table 2)
    tire_damping: 12.0              # k1 (the seed's kappa1), N*s/m (Table 2)
    suspension_damping: 2.0e+3      # k2 (the seed's kappa2), N*s/m (Table 2)
    # As in adverse.yaml: with warmup on, the constants above are the tire's at the cold-soaked
    # adverse state, and the warm-up laws pass through them there.
    tire_reference_state: adverse

/front_left/suspension_node:
  ros__parameters:
    frame_id: front_left_wheel      # header.frame_id of this corner's stamped outputs

/front_right/suspension_node:
  ros__parameters:
    frame_id: front_right_wheel

/rear_left/suspension_node:
  ros__parameters:
    frame_id: rear_left_wheel

/rear_right/suspension_node:
  ros__parameters:
    frame_id: rear_right_wheel
