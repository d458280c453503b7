"""The bridge's config dataclasses (numpy-free, so building the CLI stays cheap).

`ServeConfig` paces and guards ``fourcnet serve``; `StackConfig` is one ``fourcnet robot``.
The network side is `testbed.app.bridge.transport.NetConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from testbed.core.config import check_choice, check_range


@dataclass(frozen=True)
class ServeConfig:
    """How the bridge paces the world and guards it."""

    rate: float = 1.0
    """Real-time multiple: simulated seconds per wall second (free-running mode)."""
    lockstep: bool = False
    """Step only once every connected stack answered the latest scan (a cmd_vel stamped with
    it, or any cmd_vel since) and published its position, or after `lockstep_timeout`."""
    lockstep_timeout: float = 2.0
    """Wall seconds a lockstep tick waits for slow stacks before stepping anyway."""
    watchdog: float = 0.5
    """Simulated seconds without cmd_vel after which a robot is stopped (its firmware runs
    on simulated time, so at 1x this is 0.5 s of wall time)."""
    max_message_bytes: int = 65536
    """Received payloads above this many bytes are rejected and counted (cmd_vel is 52)."""
    wait_for_robots: float = 30.0
    """Wall seconds to wait for every robot's controller (a cmd_vel publisher token) before
    the clock starts; 0 starts at once."""
    config_period: float = 1.0
    """Wall seconds between republishing the trial config on /fourcnet/trial_config."""
    datum_latitude: float = 43.6629
    """GPS datum of the world origin, degrees north (as shipped: the University of Toronto)."""
    datum_longitude: float = -79.3957
    """GPS datum of the world origin, degrees east."""
    datum_altitude: float = 100.0
    """GPS datum altitude, metres above the WGS 84 ellipsoid."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "rate", self.rate, 0.0, 1000.0, lo_open=True)
        check_range(n, "lockstep_timeout", self.lockstep_timeout, 0.0, 600.0, lo_open=True)
        check_range(n, "watchdog", self.watchdog, 0.0, 60.0, lo_open=True)
        check_range(n, "max_message_bytes", self.max_message_bytes, 64, 1 << 30)
        check_range(n, "wait_for_robots", self.wait_for_robots, 0.0, 3600.0)
        check_range(n, "config_period", self.config_period, 0.01, 60.0)
        check_range(n, "datum_latitude", self.datum_latitude, -89.0, 89.0)
        check_range(n, "datum_longitude", self.datum_longitude, -180.0, 180.0)


@dataclass(frozen=True)
class StackConfig:
    """One external stack: which robot it drives and how it talks."""

    robot_id: int = 0
    """The robot this stack drives (namespace /robot<id>)."""
    stamped: bool = True
    """Send cmd_vel as geometry_msgs/TwistStamped (Clearpath's Jazzy driver); False = Twist."""
    config_timeout: float = 60.0
    """Wall seconds to wait for the bridge's trial config before giving up."""
    plan_mode: Literal["auto", "sync", "async"] = "auto"
    """sync: plan inside the control loop (planning takes no simulated time, as in-process);
    async: plan in a thread while control follows the held path (Nav2-style); auto: sync
    when the bridge runs in lockstep, else async."""
    map_rate: float = 1.0
    """Maps per simulated second on /robotK/map, predicted_map, confidence and grid_map,
    each sent only while a subscriber matches it; 0 declares none."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "robot_id", self.robot_id, 0, 31)
        check_range(n, "map_rate", self.map_rate, 0.0, 100.0)
        check_range(n, "config_timeout", self.config_timeout, 0.0, 3600.0, lo_open=True)
        check_choice(n, "plan_mode", self.plan_mode, ("auto", "sync", "async"))
