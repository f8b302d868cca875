"""Settings of the real-time model and the node beside the six constants (contract §1's table).

ROS-free, so parameter files validate without rclpy; the node declares these as ROS parameters.
"""

from tire_start_ros.config.schema import ParamSpec, register

NODE_PARAMETERS = [
    ParamSpec("warmup", True, "-", "run the tire warm-up model; false keeps c1 and k1 at "
              "tire_stiffness and tire_damping (the seed's constant-coefficient model)", group="node"),
    ParamSpec("soak_hours", 10.0, "h", "hours the car stood parked in the first ambient temperature "
              "received, after the tire was set at set_temperature", 0.0, 1000.0, group="node"),
    ParamSpec("coefficient_update_period", 0.1, "s", "how often (in stamp time) the warm-up "
              "model's c1, k1 are handed to the integrator; 0 = every sample", 0.0, 60.0, group="node"),
    ParamSpec("max_input_gap", 0.5, "s", "a wheel-force gap longer than this is counted and logged "
              "(the state is still advanced exactly across it)", 0.0, 3600.0, True, group="node"),
    ParamSpec("output_decimation", 1, "-", "publish every n-th sample", 1, 1_000_000, group="node"),
    ParamSpec("record", "", "path", "a bag path: record every input and output topic there "
              "(empty: no recording)", group="node"),
]
register(NODE_PARAMETERS)
