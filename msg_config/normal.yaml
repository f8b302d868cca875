# Normal (warm) operating conditions. The seed's Table 1 is missing from the source text.
# Masses and suspension are the same as Table 2, as the seed's text says.
suspension_node:
  ros__parameters:
    wheel_mass: 25.0              # m1, kg (seed: same as Table 2)
    body_mass: 700.0              # m2, kg per wheel (seed: same as Table 2)
    tire_stiffness: 1.5e+6        # c1, N/m -- ASSUMPTION: chosen from the seed's conclusion that amplitude and period differ by 10-15 %
    suspension_stiffness: 2.2e+4  # c2, N/m (seed: same as Table 2)
    tire_damping: 10.0            # k1, N*s/m -- ASSUMPTION: chosen from the seed's conclusion that amplitude and period differ by 10-15 %
    suspension_damping: 2.0e+3    # k2, N*s/m (seed: same as Table 2)
    # With warmup on, the constants above are the tire's at the normal (warm, as set) state. Said
    # here, not left to the default, so `ros2 param load` of this file after adverse.yaml resets it.
    tire_reference_state: normal
