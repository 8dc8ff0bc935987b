# Browser ground control station on 8000; MAVLink from the companion on UDP 14550.
FROM node:20-slim AS web
WORKDIR /web
COPY web/package.json web/package-lock.json ./
RUN npm ci --omit=dev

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
COPY web web
COPY --from=web /web/node_modules web/node_modules
ENV ECOSWARM_GCS_WEB_DIR=/app/web
EXPOSE 8000 14550/udp
ENTRYPOINT ["ecoswarm", "gcs"]
CMD ["--host", "0.0.0.0", "--port", "8000"]
