# inscore for a class behind nginx (TLS, the websocket upgrade Bokeh needs, one or more replicas).
#   cp deploy/env.example deploy/.env   # then set the host name and the secrets in it
#   put the certificate in deploy/certs/ (fullchain.pem, privkey.pem): docs/deploy.md, "TLS"
#   docker compose -f deploy/docker-compose.yml --env-file deploy/.env up -d --build
#   ... up -d --scale inscore=3        # three replicas: nginx finds each and keeps a browser on one
# Students open https://$INSCORE_PUBLIC_HOST/ (http:// is redirected there).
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
      # open a session. (":80" is assumed when no port is given, and https on 443 passes too.)
      INSCORE_ALLOW_WEBSOCKET_ORIGIN: "${INSCORE_PUBLIC_HOST:?set INSCORE_PUBLIC_HOST}"
      INSCORE_NUM_THREADS: "${INSCORE_NUM_THREADS:-0}"
      # Server processes per replica: 0 = one per core the container may use.
      INSCORE_NUM_PROCS: "${INSCORE_NUM_PROCS:-0}"
      # Signed session ids (at least 32 random characters) and an optional class password. Every
      # replica has the same key, so any of them accepts a login cookie another one set.
      BOKEH_SECRET_KEY: "${BOKEH_SECRET_KEY:?set BOKEH_SECRET_KEY}"
      INSCORE_PASSWORD: "${INSCORE_PASSWORD:-}"
      # nginx is the only peer: its X-Forwarded-For and X-Forwarded-Proto are believed from this
      # network only (inscore publishes no port; its peers are this project's containers).
      INSCORE_TRUSTED_PROXY: "${INSCORE_SUBNET:-172.31.250.0/24}"
      # With a password, the login page only over HTTPS (nginx says so); never over plain HTTP.
      INSCORE_PLAIN_HTTP_PASSWORD: "refuse"
      # Bytes each worker may hold in caches and runs (e.g. 1.5G); empty: from mem_limit below.
      INSCORE_MEMORY_BUDGET: "${INSCORE_MEMORY_BUDGET:-}"
      # Pages built ahead per worker; auto: from the memory budget (docs/deploy.md).
      INSCORE_PREPARED_PAGES: "${INSCORE_PREPARED_PAGES:-auto}"
      # Your own guided lab instead of the shipped one: mount its folder (volumes, below) and set
      # INSCORE_LAB=/labs/my-lab.md in deploy/.env. It is checked at start: a bad file stops
      # the container with its line and field. Empty: the shipped TTK5 lab 2.
      INSCORE_LAB: "${INSCORE_LAB:-}"
    # volumes:
    #   - ./labs:/labs:ro
    expose:
      - "5006"
    networks:
      - inscore
    # Per replica: one worker process per core. mem_limit also sizes the memory budget:
    # unless INSCORE_MEMORY_BUDGET is set, each worker may hold mem_limit / workers - 512 MiB in
    # its caches and its sessions' runs (read from the container's cgroup limit), and a run that
    # would not fit is refused with a sentence instead of the OOM killer ending a worker. 4g on
    # 2 cores: 1.5 GiB a worker, one of the dashboard's largest runs (2e6 steps, ~1.3 GB) at a
    # time per worker. See docs/deploy.md, "Sizing the memory" (and "Scaling out": replicas on
    # one host share its cores and memory).
    mem_limit: 4g

  proxy:
    # open-source nginx >= 1.27.3: `server inscore:5006 resolve` finds every replica (nginx.conf)
    image: nginx:1.28-alpine
    restart: unless-stopped
    depends_on:
      inscore:
        condition: service_healthy
    ports:
      - "80:80"
      - "443:443"
    networks:
      - inscore
    volumes:
      - ./nginx.conf:/etc/nginx/conf.d/default.conf:ro
      - ./certs:/etc/nginx/certs:ro
      - ./acme:/var/www/acme:ro

networks:
  inscore:
    ipam:
      config:
        # Change it (INSCORE_SUBNET in deploy/.env) if it overlaps a network of the host.
        - subnet: "${INSCORE_SUBNET:-172.31.250.0/24}"
