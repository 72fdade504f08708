# The project installed on python:3.11-slim; the entry point is the mission-service CLI.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY mission_service ./mission_service
COPY sim ./sim
COPY protocols ./protocols
RUN pip install .

RUN useradd --create-home --uid 1000 mission && mkdir /data && chown mission:mission /data
USER mission
WORKDIR /home/mission
ENTRYPOINT ["mission-service"]
CMD ["--help"]
