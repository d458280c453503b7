"""Hardware-in-the-loop stand-in: simulated Jackals speak ROS 2 messages over Zenoh.

``fourcnet serve`` (`testbed.app.bridge.server`) runs a world and publishes every robot's scan,
odometry, GPS, battery and tf as ROS 2 CDR on rmw_zenoh key expressions; it drives the
robots from ``cmd_vel`` and forwards trajectory points through the comms model.
``fourcnet robot --id K`` (`testbed.app.bridge.robot`) is one robot's 4CNet-E stack as its own
process, talking only to the bridge; it publishes its maps (observed, predicted, confidence,
GridMap) and, with the ``external`` planner, drives to the goal poses it is sent. `keys`
holds the rmw_zenoh naming (key expressions, liveliness tokens, attachments), `messages` the
ROS 2 types and CDR, `transport` the Zenoh session and the rmw-like node, `mcap_log` the
MCAP recorder. See ``docs/bridge.md``.
"""
