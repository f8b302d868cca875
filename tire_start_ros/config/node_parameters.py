"""Settings of the real-time model and the node beside the six constants (contract §1's table).

ROS-free, so parameter files validate without rclpy; the node declares these as ROS parameters.
"""

from tire_start_ros.core.specs import ParamSpec

NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("warmup", True, "-", "run the tire warm-up model; false keeps c1 and k1 at "
              "tire_stiffness and tire_damping (the seed's constant-coefficient model)", group="node"),
    ParamSpec("soak_hours", 10.0, "h", "hours the car stood parked in the first ambient temperature "
              "received, after the tire was set at set_temperature", 0.0, 1000.0, group="node"),
    ParamSpec("coefficient_update_period", 0.1, "s", "how often (in stamp time) the warm-up "
              "model's c1, k1 are handed to the integrator; 0 = every sample", 0.0, 60.0, group="node"),
    ParamSpec("max_input_gap", 0.5, "s", "a wheel-force gap longer than this is counted and logged "
              "(the state is still advanced exactly across it)", 0.0, 3600.0, True, group="node"),
    ParamSpec("output_decimation", 1, "-", "publish every n-th sample", 1, 1_000_000, group="node"),
    ParamSpec("tire_state_rate", 10.0, "Hz", "rate (in stamp time) of the tire-state topics "
              "tire/temperature, pressure, stiffness, damping; 0 = with every published sample",
              0.0, 1e6, group="node"),
    ParamSpec("record", "", "path", "a bag path: record every input and output topic there "
              "(empty: no recording)", group="node"),
    # ROS transport settings of suspension_node (read-only once the node runs, except stale_timeout
    # and frame_id).
    ParamSpec("input_qos", "sensor_data", "-", "QoS of the input subscriptions: sensor_data "
              "(best effort, volatile), reliable or best_effort", group="node",
              choices=("sensor_data", "reliable", "best_effort")),
    ParamSpec("input_depth", 1000, "-", "history depth (keep last) of each input subscription "
              "(1000: a 1 s stall at 1 kHz delays samples rather than dropping them)",
              1, 100_000, group="node"),
    ParamSpec("output_reliability", "reliable", "-", "reliability of the output publishers: "
              "reliable or best_effort", group="node", choices=("reliable", "best_effort")),
    ParamSpec("output_depth", 10, "-", "history depth (keep last) of each output publisher",
              1, 100_000, group="node"),
    ParamSpec("diagnostics_period", 1.0, "s", "period of /diagnostics (wall time)", 0.0, 3600.0, True,
              group="node"),
    ParamSpec("stale_timeout", 1.0, "s", "an input silent this long (wall time) is reported stale "
              "in /diagnostics", 0.0, 3600.0, True, group="node"),
    ParamSpec("max_lag", 0.02, "s", "when even the shortest real-time lag (node clock minus sample "
              "stamp) of a diagnostics period exceeds this, the node is falling behind and /diagnostics "
              "reports overload", 0.0, 3600.0, True, group="node"),
    ParamSpec("frame_id", "", "-", "header.frame_id of the stamped outputs", group="node"),
    ParamSpec("executor", "events", "-", "rclpy executor of the node process: events (rclpy's "
              "C++ EventsExecutor, experimental in Jazzy, much less CPU per message) or single_threaded",
              group="node", choices=("events", "single_threaded")),
)

# Settings fixed for the life of the node (subscriptions, publishers, the bag and the timer exist).
READ_ONLY = frozenset({"record", "input_qos", "input_depth", "output_reliability", "output_depth",
                       "diagnostics_period", "executor"})
