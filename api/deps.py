"""Shared dependencies as `Annotated` aliases; tests swap them with ``app.dependency_overrides``."""

from __future__ import annotations

import hmac
from functools import cached_property
from typing import Annotated

import redis
import redis.asyncio
from fastapi import Depends, Request
from redis.asyncio.retry import Retry
from redis.backoff import ExponentialBackoff
from rq import Queue
from rq.serializers import JSONSerializer

from api.problems import ApiError
from core.settings import Settings
from worker.store import Store

#: Redis socket timeouts, s: a down Redis must give a quick 503, never a hang.
REDIS_CONNECT_TIMEOUT_S = 2.0
REDIS_SOCKET_TIMEOUT_S = 5.0
#: Retries of a command of the asyncio client whose connection dropped: after a Redis restart
#: each pooled connection fails its first command ("Connection closed by server"), which would
#: end the next SSE stream empty.
AREDIS_RETRIES = 1


class Services:
    """The app's connections and store, created lazily (nothing connects at import or startup).

    Parameters
    ----------
    settings : Settings
        The configuration of this API process.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings

    def _need_url(self) -> str:
        if not self.settings.redis_url:
            raise ApiError(503, "no Redis configured: set REDIS_URL, or run `taskgrasp serve`",
                           kind="queue-unavailable")
        return self.settings.redis_url

    @cached_property
    def store(self) -> Store:
        """The mesh and result store."""
        return Store(self.settings.store_dir)

    @cached_property
    def redis(self) -> redis.Redis:
        """Synchronous client (RQ, job records), for threadpool routes."""
        return redis.Redis.from_url(self._need_url(), socket_connect_timeout=REDIS_CONNECT_TIMEOUT_S,
                                    socket_timeout=REDIS_SOCKET_TIMEOUT_S, health_check_interval=30)

    @cached_property
    def aredis(self) -> redis.asyncio.Redis:
        """Asyncio client for the SSE streams (blocking XREAD without holding a thread)."""
        # The read timeout must outlast the longest blocking XREAD of an SSE stream.
        read_timeout = self.settings.sse_keepalive_s + REDIS_SOCKET_TIMEOUT_S
        retry = Retry(ExponentialBackoff(cap=0.5, base=0.05), AREDIS_RETRIES)
        return redis.asyncio.Redis.from_url(self._need_url(), socket_connect_timeout=REDIS_CONNECT_TIMEOUT_S,
                                            socket_timeout=read_timeout, health_check_interval=30,
                                            retry=retry, retry_on_error=[redis.exceptions.ConnectionError])

    @cached_property
    def queue(self) -> Queue:
        """The RQ queue (JSON serializer: nothing is pickled)."""
        return Queue(self.settings.queue, connection=self.redis, serializer=JSONSerializer)

    async def aclose(self) -> None:
        """Close the connections that were opened."""
        if "aredis" in self.__dict__:
            await self.aredis.aclose()
        if "redis" in self.__dict__:
            self.redis.close()


def get_services(request: Request) -> Services:
    """The app's `Services`."""
    return request.app.state.services


ServicesDep = Annotated[Services, Depends(get_services)]


def get_settings_dep(services: ServicesDep) -> Settings:
    """The app's settings."""
    return services.settings


def get_store(services: ServicesDep) -> Store:
    """The app's store."""
    return services.store


SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
StoreDep = Annotated[Store, Depends(get_store)]


def require_api_key(request: Request, settings: SettingsDep) -> None:
    """With ``TASKGRASP_API_KEY`` set, demand it as ``X-API-Key``, a Bearer token, or ``?api_key=``.

    The query form exists for ``EventSource``, which cannot send headers.
    """
    expected = settings.api_key
    if not expected:
        return
    given = request.headers.get("x-api-key")
    auth = request.headers.get("authorization", "")
    if not given and auth.lower().startswith("bearer "):
        given = auth[7:].strip()
    given = given or request.query_params.get("api_key")
    if not given or not hmac.compare_digest(given.encode(), expected.encode()):
        raise ApiError(401, "missing or wrong API key (send X-API-Key, or Authorization: Bearer)",
                       title="Unauthorized", kind="unauthorized", headers={"WWW-Authenticate": "Bearer"})
