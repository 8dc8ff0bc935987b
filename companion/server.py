"""Run the API with uvicorn: in the foreground (CLI) or in a thread (tests, demo)."""

from __future__ import annotations

import socket
import threading
import time

import uvicorn

from companion.api import create_app
from companion.service import CompanionService
from ecoswarm_common.log_redact import uvicorn_log_config


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class ApiThread:
    """uvicorn in a daemon thread; ``stop()`` asks it to exit."""

    def __init__(self, service: CompanionService, host: str = "127.0.0.1",
                 port: int | None = None, api_token: str | None = None) -> None:
        self.host, self.port = host, port or free_port(host)
        app = create_app(service, api_token)
        self.token: str = app.state.api_token  # the bearer token clients must send
        config = uvicorn.Config(app, host=self.host, port=self.port,
                                log_level="warning", lifespan="off",
                                log_config=uvicorn_log_config())
        self.server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self.server.run, name="api", daemon=True)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def start(self, timeout_s: float = 10.0) -> ApiThread:
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while not self.server.started:
            if time.monotonic() > deadline or not self._thread.is_alive():
                raise RuntimeError(f"API server did not start on {self.url}")
            time.sleep(0.02)
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self._thread.join(timeout=5.0)
