"""How many processes a job's robustness stage may use: the cores, shared by the jobs that want one.

A job that runs alone on a 2-core machine plans on both cores (`core.plan`'s ``workers``); while
other jobs run or wait, each job keeps to its share, so a full queue still runs one job per core
and per worker process. Decided once, when the job starts, from the queue in Redis:

    workers = max(1, cores // (jobs started on the queue, this one included + jobs waiting))

``TASKGRASP_PLAN_WORKERS`` > 0 overrides it.
"""

from __future__ import annotations

import logging

from redis import Redis
from redis.exceptions import RedisError

from core.planner import cpu_count
from core.settings import get_settings

log = logging.getLogger(__name__)


def plan_workers(connection: Redis, queue_name: str) -> int:
    """Processes for the robustness stage of a job starting now on `queue_name` (≥ 1).

    Parameters
    ----------
    connection : Redis
        The queue's connection.
    queue_name : str
        RQ queue the job came from (its ``origin``).
    """
    fixed = get_settings().plan_workers
    if fixed:
        return fixed
    cores = cpu_count()
    if cores <= 1:
        return 1
    from rq import Queue

    queue = Queue(queue_name, connection=connection)
    try:
        started = connection.zcard(queue.started_job_registry.key)  # this job is in it already
        waiting = queue.count
    except RedisError:
        log.warning("could not read the queue's load; planning on one core", exc_info=True)
        return 1
    return max(1, cores // max(1, started + waiting))
