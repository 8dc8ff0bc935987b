# Companion service: plans, streams setpoints, routes MAVLink; HTTP API on 8100.
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 NUMBA_CACHE_DIR=/tmp/numba
WORKDIR /app
COPY pyproject.toml README.md ./
COPY ecoswarm_common ecoswarm_common
COPY ecoswarm ecoswarm
COPY firmware_sitl firmware_sitl
COPY companion companion
COPY gcs gcs
RUN pip install --no-cache-dir .
EXPOSE 8100
ENTRYPOINT ["ecoswarm", "companion"]
