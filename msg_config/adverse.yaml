# Seed paper, Table 2: suspension parameters under adverse conditions
# (Toyota Hilux, 265/70R16, after 10 h parked at -30 °C; pressure set to 0.24 MPa at +20 °C, 20 % lower next morning).
suspension_node:
  ros__parameters:
    wheel_mass: 25.0              # m1, kg (Table 2)
    body_mass: 700.0              # m2, kg per wheel (Table 2)
    tire_stiffness: 1.7e+6        # c1, N/m (Table 2)
    suspension_stiffness: 2.2e+4  # c2, N/m (Table 2)
    tire_damping: 12.0            # k1 (the seed's kappa1), N*s/m (Table 2)
    suspension_damping: 2.0e+3    # k2 (the seed's kappa2), N*s/m (Table 2)
    # With warmup on, the constants above are the tire's at the cold-soaked adverse state; the
    # warm-up laws pass through them there (README, parameter table).
    tire_reference_state: adverse
