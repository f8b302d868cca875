# Quanser Active Suspension Experiment: the rig maker's nominal values
# (see ../shared/datasets/quanser_rig/README.md). Plates: base = road, middle = wheel, top = body.
suspension_node:
  ros__parameters:
    wheel_mass: 1.0               # m1, kg
    body_mass: 2.45               # m2, kg
    tire_stiffness: 2500.0        # c1, N/m
    suspension_stiffness: 900.0   # c2, N/m
    tire_damping: 5.0             # k1, N*s/m
    suspension_damping: 7.5       # k2, N*s/m
    # Stated so that `ros2 param load` of this file after adverse.yaml resets it (see normal.yaml).
    tire_reference_state: normal
