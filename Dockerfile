# The lab image for docker-compose.yml: the same locked environment as `make install`; gcc for the C
# replay kernels (learners/native; without it the lab falls back to the numba kernels).
FROM python:3.11-slim
RUN apt-get update && apt-get install -y --no-install-recommends make nodejs npm gcc libc6-dev && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY . .
RUN make install frontend
ENV PATH="/app/.venv/bin:${PATH}"
EXPOSE 8000 8081
CMD ["erlab", "serve", "--host", "0.0.0.0"]
