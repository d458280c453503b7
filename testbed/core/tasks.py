"""Independent tasks on a Ray cluster: the backend of ``fourcnet study --ray`` and
``fourcnet data generate --ray``.

`ray_tasks` submits one task per item (one CPU each, the thread limits of `THREAD_ENV`),
resubmits a task whose worker or node died up to ``retries`` times, and yields results as
they finish. Ray is imported only here, and only when called (``pip install 'fourcnet[ray]'``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

from testbed.core.config import ConfigError

THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
"""Thread limits of a worker: one task per core."""


def ray_tasks(
    fn: Callable[[Any], Any], items: Sequence[Any], address: str, retries: int
) -> Iterator[tuple[int, Any, str | None]]:
    """Yield ``(index, result, error)`` for ``fn(items[index])`` run as Ray tasks, in the
    order they finish. ``error`` is None on success, else one line naming the Ray error (the
    task raised, or its worker was lost more than ``retries`` times) and ``result`` is None.

    ``address``: ``auto`` (RAY_ADDRESS, a running local cluster, or a new local instance) or
    a cluster address. A Ray instance started here is shut down at the end; unfinished tasks
    are cancelled when the caller stops early.
    """
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install 'fourcnet[ray]'") from None
    started = not ray.is_initialized()
    if started:
        ray.init(
            address=None if address == "auto" else address,
            include_dashboard=False,
            log_to_driver=False,
            runtime_env={"env_vars": THREAD_ENV},
        )
    task = ray.remote(num_cpus=1, max_retries=retries)(fn)
    refs = {task.remote(item): i for i, item in enumerate(items)}
    left = list(refs)
    try:
        while left:
            done, left = ray.wait(left, num_returns=1)
            for ref in done:
                try:
                    yield refs[ref], ray.get(ref), None
                except ray.exceptions.RayError as exc:
                    why = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0]}"[:300]
                    yield refs[ref], None, why
    finally:
        for ref in left:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
