"""The planner registry: every planner installed, the core's own included, by name.

Entries come from the ``fourcnet.planners`` entry-point group (`testbed.core.plugins`); the
core's are the factories of `planner.catalog`. ``PLANNERS.make(name, ctx)`` builds one robot's
`planner.base.Planner`; an unknown name is a ConfigError listing the names installed.
"""

from __future__ import annotations

from testbed.core.plugins import Registry

PLANNERS = Registry("fourcnet.planners", "planner")
"""Named planner factories, ``factory(ctx) -> Planner`` with ``ctx.config`` a `PlannerConfig`."""

DEFAULT = "visibility"
"""The planner a trial uses unless told otherwise (`TrialConfig.planner`)."""
