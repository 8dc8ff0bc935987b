# SITL vehicles: MAVLink TCP servers on 5760 + 10 i.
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
EXPOSE 5760 5770
ENTRYPOINT ["ecoswarm", "sitl"]
CMD ["--instances", "2", "--tcp-host", "0.0.0.0", "--state-dir", "/data"]
