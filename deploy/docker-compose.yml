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
      # Your own guided lab instead of the shipped one: mount its folder (volumes, below) and set
      # INSCORE_LAB=/labs/my-lab.md in deploy/.env. It is checked at start: a bad file stops
      # the container with its line and field. Empty: the shipped TTK5 lab 2.
      INSCORE_LAB: "${INSCORE_LAB:-}"
    # volumes:
    #   - ./labs:/labs:ro
    expose:
      - "5006"
    # One container, one worker process per core; give it the machine's cores and memory
    # (about 0.5 GB per worker plus the sessions).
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
