# inscore for a class behind nginx (which forwards the websocket upgrade Bokeh needs).
#   cp deploy/env.example deploy/.env   # then set the host name and the secrets in it
#   docker compose -f deploy/docker-compose.yml --env-file deploy/.env up -d --build
# Students open http://$INSCORE_PUBLIC_HOST/ (put TLS in front, or use nginx's ssl directives).
services:
  inscore:
    build:
      context: ..
      dockerfile: Dockerfile
    image: inscore:latest
    restart: unless-stopped
    environment:
      INSCORE_PORT: "5006"
      INSCORE_ADDRESS: "0.0.0.0"
      # The host:port the students' browsers show in the address bar; nothing else may
      # open a session. (":80" is assumed when no port is given.)
      INSCORE_ALLOW_WEBSOCKET_ORIGIN: "${INSCORE_PUBLIC_HOST:?set INSCORE_PUBLIC_HOST}"
      INSCORE_NUM_THREADS: "${INSCORE_NUM_THREADS:-4}"
      # Server processes: 0 = one per core the container may use.
      INSCORE_NUM_PROCS: "${INSCORE_NUM_PROCS:-0}"
      # Signed session ids (at least 32 random characters) and an optional class password.
      BOKEH_SECRET_KEY: "${BOKEH_SECRET_KEY:?set BOKEH_SECRET_KEY}"
      INSCORE_PASSWORD: "${INSCORE_PASSWORD:-}"
      # Bytes each worker may hold in caches and runs (e.g. 1.5G); empty: from mem_limit below.
      INSCORE_MEMORY_BUDGET: "${INSCORE_MEMORY_BUDGET:-}"
      # Your own guided lab instead of the shipped one: mount its folder (volumes, below) and set
      # INSCORE_LAB=/labs/my-lab.md in deploy/.env. It is checked at start: a bad file stops
      # the container with its line and field. Empty: the shipped TTK5 lab 2.
      INSCORE_LAB: "${INSCORE_LAB:-}"
    # volumes:
    #   - ./labs:/labs:ro
    expose:
      - "5006"
    # One container, one worker process per core. mem_limit also sizes the memory budget:
    # unless INSCORE_MEMORY_BUDGET is set, each worker may hold mem_limit / workers - 512 MiB in
    # its caches and its sessions' runs (read from the container's cgroup limit), and a run that
    # would not fit is refused with a sentence instead of the OOM killer ending a worker. 4g on
    # 2 cores: 1.5 GiB a worker, one of the dashboard's largest runs (2e6 steps, ~1.3 GB) at a
    # time per worker. See docs/deploy.md, "Sizing the memory".
    mem_limit: 4g

  proxy:
    image: nginx:1.27-alpine
    restart: unless-stopped
    depends_on:
      inscore:
        condition: service_healthy
    ports:
      - "80:80"
    volumes:
      - ./nginx.conf:/etc/nginx/conf.d/default.conf:ro
