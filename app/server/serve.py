"""Serve the dashboard for a class: ``inscore dashboard [FLAGS]``.

One Bokeh document per browser tab, built by the page factory that :func:`main` is given
(:mod:`app.dashboard`, the composition root, gives :func:`app.page.dashboard.create_app`), in
one server process per core: with ``--num-procs`` above 1 (the default on a machine with
several cores) a router (:mod:`app.server.router`) listens on the port and hands each
connection to a worker process, keeping a session's websocket on the process that built its
page. Pages and static files are gzipped and websocket messages use permessage-deflate
(:mod:`app.server.compression`). Every setting has a safe default, can be set by an
environment variable (what the Docker image uses) and is overridden by its flag; the
secrets are environment variables only. ``inscore dashboard --help`` describes every flag,
and :func:`flag_table` gives the table of all the settings (flag, environment variable,
default, what), both from the definitions here (:data:`_OPTIONS`, :data:`_SWITCHES`,
:data:`_ENV_ONLY`).

``BOKEH_SECRET_KEY`` (at least 32 characters) turns on signed session ids: a session id
or token not signed with it is refused. ``INSCORE_PASSWORD`` turns on Panel's basic-auth
login page (any user name, this password); its cookie is signed with
``INSCORE_COOKIE_SECRET``, else one derived from ``BOKEH_SECRET_KEY``, else a random one
per process (a restart then logs everyone out). Secrets are read from the environment
only, so they never show in ``ps``.

``--lab FILE`` serves the teacher's lab file (Markdown steps with a TOML front matter each,
:mod:`inscore.lab.format`) in the Lab tab instead of the shipped one. The file is read and
checked at start, before any server process starts: a bad file stops the command with the
parser's sentence naming its line and field (exit code 2). Each process that serves reads it
again (the router's workers get the same flag or environment variable) and the page factory
takes it from :func:`current_lab`.

``--memory-budget`` (bytes, or with a suffix: ``1.5G``, ``800M``) is what each server process
may hold in its caches and its sessions' runs (:mod:`inscore.caches`): the caches share it, and a
run that would not fit is refused before it starts with a sentence naming the memory it needs and
what is free. Its default is the container's memory limit (cgroup v2 ``memory.max``, v1
``memory.limit_in_bytes``), else the machine's memory, divided by the number of processes, less
:data:`MEMORY_HEADROOM` per process for the interpreter, Panel, the prepared pages and the
sessions' documents (:func:`default_memory_budget`): a container's ``mem_limit`` sizes it.

``--prepared-pages`` (:mod:`app.server.pool`) is how many pages each process keeps built ahead
for a class that opens the link at once. Its default, ``auto``, sizes it from the memory budget
(:func:`auto_prepared_pages`): :data:`PREPARED_PAGE_BYTES` a page, at most an eighth of the
budget, between :data:`AUTO_PREPARED_MIN` and :data:`AUTO_PREPARED_MAX` pages. The headroom
already counts :data:`AUTO_PREPARED_MIN` of them; the memory of the pages above that is taken
from the budget (so a process still holds at most its share of the memory limit): with a
2 GiB share (a 4 GiB container on 2 cores) that is 38 pages and a budget of 1.41 GiB instead of
1.5; with a 3 GiB share or more, 64 pages. A number (0: none, every page built in its request)
leaves the budget as it is.

Each process raises its limit of open files (``RLIMIT_NOFILE``) to the hard limit when it starts:
a class's connections, and a flood of them, are bounded by the router's own limits
(:mod:`app.server.router`), not by the soft default of 1024. ``--header-timeout`` is how long
the router (with several processes) lets a new connection take to send its first request's
headers before it closes it.

``/liveness`` answers ``{"/liveness": true}`` without a login (for the Docker
HEALTHCHECK). ``--metrics`` adds ``/inscore-metrics``: JSON with the number of open
sessions, of live Bokeh documents in memory, the resident memory and the pid of the process
that answered, for the deployment tests; it is off by default (it needs no login).
The snapshot also has ``memory``: the budget, the bytes each cache holds and those of the
runs (:meth:`inscore.caches.MemoryBudget.snapshot`). ``/inscore-metrics?documents=0`` leaves
out the count of documents, whose garbage collection holds the event loop for most of a second
with the prepared pages: the snapshot to poll. With several processes each request is answered
by one worker.

``--trusted-proxy`` (comma-separated addresses or networks, e.g. ``172.16.0.0/12``) names the
reverse proxies whose ``X-Forwarded-For``/``X-Real-IP`` and ``X-Forwarded-Proto`` headers are
believed (:mod:`app.server.proxy`): the router admits pages per client address as the proxy
forwards it, and a request the proxy received over HTTPS counts as encrypted. Anyone else's such
headers are ignored. With ``INSCORE_PASSWORD`` set, the login page is shown only over an
encrypted connection (:mod:`app.server.login`); over plain HTTP ``--plain-http-password`` says
what happens: ``loopback`` (default) shows it to a browser on this machine only, ``refuse`` to
nobody, ``allow`` to anyone (every other request gets one sentence saying to open the
``https://`` address).

The server never runs in development (autoreload) mode.
"""

from __future__ import annotations

import argparse
import hashlib
import hmac
import os
import secrets
import signal
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from .banner import DISCONNECT_MESSAGE, session_app
from .hooks import install_fault_hook, metrics_handler, metrics_snapshot
from .proxy import PLAIN_HTTP_PASSWORD_MODES, TrustedProxies

__all__ = ["MEMORY_HEADROOM", "PREPARED_PAGE_BYTES", "Settings", "SettingsError", "auto_prepared_pages",
           "build_parser", "current_lab", "default_memory_budget", "flag_table", "healthcheck",
           "install_fault_hook", "load_lab", "main", "memory_limit", "metrics_snapshot", "prepare_panel",
           "raise_open_files_limit", "resolve_settings", "server_kwargs", "session_app", "DISCONNECT_MESSAGE"]

DEFAULT_PORT = 5006
DEFAULT_ADDRESS = "127.0.0.1"
DEFAULT_NUM_THREADS = 0  # one engine thread per core
DEFAULT_NUM_PROCS = 0  # one per core
DEFAULT_PREPARED_PAGES = "auto"  # from the memory budget (auto_prepared_pages)
DEFAULT_PREPARE_AFTER_S = 5.0  # app.server.pool.QUIET_S, the pool's own default (a test keeps them equal)
#: Memory a prepared page holds (its document, models and JSON): measured ~4.2 MiB each (the
#: resident memory of a process with 0 and with 60 pages, ``benchmarks/class_size.py``), rounded up.
PREPARED_PAGE_BYTES = 5 * 2**20
#: ``--prepared-pages auto``: at least this many (the headroom counts them; app.server.pool.DEFAULT_SIZE) ...
AUTO_PREPARED_MIN = 20
#: ... and at most this many per process: two processes then open a class of 100 at once with room
#: for an uneven split, and the builder refills a process in about half a minute of one core.
AUTO_PREPARED_MAX = 64
#: ... using at most this share of the memory budget.
AUTO_PREPARED_SHARE = 1 / 8
#: permessage-deflate level of websocket messages: level 1 keeps most of level 6's saving on
#: the JSON of a tab's figures for about a quarter of the server's CPU.
WEBSOCKET_COMPRESSION_LEVEL = 1
DEFAULT_CHECK_UNUSED_MS = 10_000
DEFAULT_UNUSED_LIFETIME_MS = 60_000
DEFAULT_MAX_MESSAGE_BYTES = 256 * 1024
DEFAULT_HEADER_TIMEOUT_S = 10  # app.server.router.DEFAULT_PEEK_TIMEOUT (not imported: a POSIX-only module)
METRICS_PATH = "/inscore-metrics"
#: Memory per server process that the budget leaves for the interpreter, Panel, Bokeh and numba,
#: :data:`AUTO_PREPARED_MIN` prepared pages and the sessions' documents (an idle worker with 20
#: prepared pages holds about 250 MiB, with 60 about 400 MiB).
MEMORY_HEADROOM = 512 * 2**20
#: The smallest budget a process is given (a smaller one would refuse the lab's own run).
MIN_MEMORY_BUDGET = 64 * 2**20

#: flag -> (environment variable, type, default, help)
_OPTIONS: dict[str, tuple[str, type, object, str]] = {
    "port": ("INSCORE_PORT", int, DEFAULT_PORT, "TCP port to listen on"),
    "address": ("INSCORE_ADDRESS", str, DEFAULT_ADDRESS,
                "address to listen on; 0.0.0.0 for every interface (the Docker image)"),
    "allow-websocket-origin": ("INSCORE_ALLOW_WEBSOCKET_ORIGIN", str, None,
                               "comma-separated HOST[:PORT] the browser's page may come from, e.g. "
                               "class.example.org (default localhost:PORT,127.0.0.1:PORT; never *)"),
    "num-threads": ("INSCORE_NUM_THREADS", int, DEFAULT_NUM_THREADS,
                    "threads for the engine's runs and tab builds, per process (0: one per core); "
                    "the sessions' callbacks run on the event loop"),
    "num-procs": ("INSCORE_NUM_PROCS", int, DEFAULT_NUM_PROCS,
                  "server processes (0: one per core); a session stays on the process that built it"),
    "check-unused-sessions": ("INSCORE_CHECK_UNUSED_SESSIONS", int, DEFAULT_CHECK_UNUSED_MS,
                              "how often to look for closed sessions to clean up, ms"),
    "unused-session-lifetime": ("INSCORE_UNUSED_SESSION_LIFETIME", int, DEFAULT_UNUSED_LIFETIME_MS,
                                "how long a session with no connection is kept, ms"),
    "websocket-max-message-size": ("INSCORE_WEBSOCKET_MAX_MESSAGE_SIZE", int, DEFAULT_MAX_MESSAGE_BYTES,
                                   "largest websocket message a browser may send, bytes"),
    "prefix": ("INSCORE_PREFIX", str, "", "URL prefix when served under a sub-path, e.g. /ins"),
    "trusted-proxy": ("INSCORE_TRUSTED_PROXY", str, None,
                      "comma-separated addresses or networks of the reverse proxies whose X-Forwarded-For, "
                      "X-Real-IP and X-Forwarded-Proto are believed, e.g. 172.16.0.0/12 (default: none)"),
    "plain-http-password": ("INSCORE_PLAIN_HTTP_PASSWORD", str, "loopback",
                            "with INSCORE_PASSWORD, whether the login page is shown over plain HTTP: "
                            "loopback (a browser on this machine only), refuse, or allow"),
    "prepared-pages": ("INSCORE_PREPARED_PAGES", str, DEFAULT_PREPARED_PAGES,
                       "pages built ahead while idle, per process, for a class opening the link at once: "
                       f"auto (from the memory budget: {PREPARED_PAGE_BYTES >> 20} MiB a page, at most "
                       f"an eighth of it, {AUTO_PREPARED_MIN} to {AUTO_PREPARED_MAX}) or a number "
                       "(0: build each page in its request)"),
    "prepare-after": ("INSCORE_PREPARE_AFTER", float, DEFAULT_PREPARE_AFTER_S,
                      "s with no new page and no run asked for before the prepared pages are built "
                      "again (between 0.2 and 600): shorter refills them sooner, longer keeps the "
                      "builds further from a class at work"),
    "lab": ("INSCORE_LAB", str, "",
            "a lab file (Markdown steps with TOML front matter) for the Lab tab, checked at start "
            "(default: the shipped TTK5 lab 2)"),
    "header-timeout": ("INSCORE_HEADER_TIMEOUT", int, DEFAULT_HEADER_TIMEOUT_S,
                       "s a new connection may take to send its first request's headers (several processes)"),
    "memory-budget": ("INSCORE_MEMORY_BUDGET", str, None,
                      "bytes each process may hold in caches and runs, e.g. 1.5G (default: the "
                      "container's memory limit, else the machine's, / processes - 512M)"),
}
#: switch flag -> (environment variable, default, help)
_SWITCHES: dict[str, tuple[str, str, str]] = {
    "metrics": ("INSCORE_METRICS=1", "off",
                f"serve {METRICS_PATH} (session/document counts, memory; ?documents=0 without the "
                "document count, the snapshot to poll)"),
    "no-compression": ("INSCORE_COMPRESSION=0", "compressed",
                       "send pages, static files and websocket messages uncompressed"),
    "healthcheck": ("", "off", "do not serve: exit 0 if the server with these settings answers /liveness "
                               "on 127.0.0.1 within 5 s, else 1 (the Docker HEALTHCHECK)"),
}
#: settings read from the environment only (secrets stay out of ``ps``): variable -> (default, what)
_ENV_ONLY: dict[str, tuple[str, str]] = {
    "BOKEH_SECRET_KEY": ("unset: unsigned session ids",
                         "at least 32 characters: session ids are signed, others refused"),
    "INSCORE_PASSWORD": ("unset: no login page", "a login page (any user name, this password)"),
    "INSCORE_COOKIE_SECRET": ("derived from the secret key",
                              "signs the login cookie (else random per start)"),
    "INSCORE_FAULT_FILE": ("unset",
                           "tests only: the engine fails while this file exists (install_fault_hook)"),
}


class Settings(argparse.Namespace):
    """The resolved server settings (see the module docstring for each one)."""

    port: int
    address: str
    allow_websocket_origin: list[str]
    num_threads: int
    num_procs: int
    worker_fd: int | None
    compression: bool
    check_unused_sessions: int
    unused_session_lifetime: int
    websocket_max_message_size: int
    prefix: str
    trusted_proxy: TrustedProxies
    plain_http_password: str
    prepared_pages: int
    prepare_after: float
    lab: str
    header_timeout: int
    memory_budget: int
    metrics: bool
    healthcheck: bool
    secret_key: str | None
    password: str | None
    cookie_secret: str | None


class SettingsError(ValueError):
    """A setting out of its allowed range; the message names it and the range."""


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``inscore dashboard``; every flag defaults to its environment variable."""
    p = argparse.ArgumentParser(
        prog="inscore dashboard",
        description="Serve the live INS + Kalman filter dashboard (one session per browser tab). "
                    "Each flag overrides its environment variable; secrets (BOKEH_SECRET_KEY, "
                    "INSCORE_PASSWORD, INSCORE_COOKIE_SECRET) come from the environment only.")
    for flag, (env, typ, default, help_) in _OPTIONS.items():
        conv = _number_flag(flag, typ) if typ in (int, float) else typ
        p.add_argument(f"--{flag}", type=conv, default=None,
                       metavar="X", help=f"{help_} [env {env}; default {default}]")
    for flag, (env, default, help_) in _SWITCHES.items():
        where = f" [env {env}; default {default}]" if env else ""
        if flag == "no-compression":
            p.add_argument("--no-compression", dest="compression", action="store_false", default=None,
                           help=help_ + where)
        else:
            p.add_argument(f"--{flag}", action="store_true", default=None if env else False,
                           help=help_ + where)
    p.add_argument("--worker-fd", type=int, default=None, help=argparse.SUPPRESS)  # the router's workers
    return p


def flag_table() -> str:
    """Every setting of ``inscore dashboard`` as a Markdown table: flag, environment variable,
    default and what it does, from the definitions the parser is built of (:func:`build_parser`)."""

    def cell(text) -> str:
        return str(text).replace("|", "\\|")

    def default_text(flag: str, default) -> str:
        if default is None or default == "":
            return "(none)" if flag == "prefix" else "(see what)"
        return f"{default}"

    rows = ["| flag | environment variable | default | what |", "| --- | --- | --- | --- |"]
    for flag, (env, _, default, help_) in _OPTIONS.items():
        rows.append(f"| `--{flag}` | `{env}` | {cell(default_text(flag, default))} | {cell(help_)} |")
    for flag, (env, default, help_) in _SWITCHES.items():
        rows.append(f"| `--{flag}` | {f'`{env}`' if env else ''} | {cell(default)} | {cell(help_)} |")
    for env, (default, what) in _ENV_ONLY.items():
        rows.append(f"| | `{env}` | {cell(default)} | {cell(what)} |")
    return "\n".join(rows) + "\n"


def _number_flag(flag: str, typ: type) -> Callable[[str], int | float]:
    """The argparse type of a number flag: ``int`` (a whole number) or ``float`` (seconds)."""
    what = "a whole number" if typ is int else "a number of seconds"

    def conv(text: str):
        try:
            return typ(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{flag} = {text!r}: give {what}") from None
    return conv


def _env_value(flag: str, env: dict[str, str]):
    name, typ, default, _ = _OPTIONS[flag]
    raw = env.get(name)
    if raw is None or raw.strip() == "":
        return default
    if typ is int:
        try:
            return int(raw)
        except ValueError:
            raise SettingsError(f"{name} = {raw!r} is not allowed: give a whole number.") from None
    if typ is float:
        try:
            return float(raw)
        except ValueError:
            raise SettingsError(f"{name} = {raw!r} is not allowed: give a number of seconds.") from None
    return raw.strip()


def _check_range(name: str, value: int, lo: int, hi: int) -> None:
    if not lo <= value <= hi:
        raise SettingsError(f"{name} = {value} is not allowed: it must be between {lo} and {hi}.")


def resolve_settings(argv: Sequence[str], env: dict[str, str] | None = None) -> Settings:
    """Settings from ``argv`` (flags) over ``env`` (environment variables) over defaults.

    Raises :class:`SettingsError` (a ``ValueError``) naming the setting and its allowed range.
    """
    env = dict(os.environ if env is None else env)
    ns = build_parser().parse_args(list(argv), namespace=Settings())
    for flag in _OPTIONS:
        attr = flag.replace("-", "_")
        if getattr(ns, attr) is None:
            setattr(ns, attr, _env_value(flag, env))
    if ns.metrics is None:
        ns.metrics = env.get("INSCORE_METRICS", "").strip().lower() in ("1", "true", "yes", "on")
    if ns.compression is None:
        ns.compression = env.get("INSCORE_COMPRESSION", "1").strip().lower() not in ("0", "false", "no",
                                                                                     "off")
    _check_range("port", ns.port, 1, 65535)
    _check_range("num-threads", ns.num_threads, 0, 64)
    _check_range("num-procs", ns.num_procs, 0, 64)
    ns.prepared_pages = _prepared_pages_value(ns.prepared_pages)
    _check_range("header-timeout", ns.header_timeout, 1, 300)
    _check_range("prepare-after", ns.prepare_after, 0.2, 600)
    if ns.num_procs == 0:
        ns.num_procs = core_count()
    if ns.memory_budget is None:
        ns.memory_budget = default_memory_budget(ns.num_procs)
    else:
        from inscore.caches import parse_bytes

        try:
            ns.memory_budget = parse_bytes(ns.memory_budget)
        except ValueError as exc:
            raise SettingsError(f"memory-budget: {exc}.") from None
        if ns.memory_budget < MIN_MEMORY_BUDGET:
            raise SettingsError(f"memory-budget = {ns.memory_budget} bytes is not allowed: it must be at "
                                f"least {MIN_MEMORY_BUDGET // 2**20}M.")
    if ns.prepared_pages is None:  # auto: the pages above the headroom's come out of the budget
        ns.prepared_pages = auto_prepared_pages(ns.memory_budget)
        ns.memory_budget = max(MIN_MEMORY_BUDGET, ns.memory_budget - PREPARED_PAGE_BYTES * max(
            0, ns.prepared_pages - AUTO_PREPARED_MIN))
    _check_range("check-unused-sessions", ns.check_unused_sessions, 100, 3_600_000)
    _check_range("unused-session-lifetime", ns.unused_session_lifetime, 100, 86_400_000)
    _check_range("websocket-max-message-size", ns.websocket_max_message_size, 4096, 100 * 2**20)
    origins = ns.allow_websocket_origin
    if origins is None:
        origins = f"localhost:{ns.port},127.0.0.1:{ns.port}"
    ns.allow_websocket_origin = [o.strip() for o in origins.split(",") if o.strip()]
    if not ns.allow_websocket_origin:
        raise SettingsError("allow-websocket-origin is empty: give at least one HOST[:PORT].")
    if "*" in ns.allow_websocket_origin:
        print("inscore dashboard: warning: allow-websocket-origin '*' lets any web site open "
              "sessions on this server; give the public HOST[:PORT] instead.", file=sys.stderr)
    try:
        ns.trusted_proxy = TrustedProxies(ns.trusted_proxy or "")
    except ValueError as exc:
        raise SettingsError(f"trusted-proxy: {exc}.") from None
    ns.plain_http_password = ns.plain_http_password.strip().lower()
    if ns.plain_http_password not in PLAIN_HTTP_PASSWORD_MODES:
        raise SettingsError(f"plain-http-password = {ns.plain_http_password!r} is not allowed: it must be "
                            f"one of {', '.join(PLAIN_HTTP_PASSWORD_MODES)}.")
    if ns.prefix and not ns.prefix.startswith("/"):
        ns.prefix = "/" + ns.prefix
    ns.prefix = ns.prefix.rstrip("/")
    ns.secret_key = env.get("BOKEH_SECRET_KEY") or None
    if ns.secret_key is not None and len(ns.secret_key) < 32:
        raise SettingsError(f"BOKEH_SECRET_KEY has {len(ns.secret_key)} characters: it must have at "
                            "least 32 (make one with: python -c \"import secrets; "
                            "print(secrets.token_urlsafe(32))\").")
    ns.password = env.get("INSCORE_PASSWORD") or None
    ns.cookie_secret = env.get("INSCORE_COOKIE_SECRET") or None
    if ns.password and ns.cookie_secret is None:
        if ns.secret_key:
            ns.cookie_secret = hmac.new(ns.secret_key.encode(), b"inscore-cookie",
                                        hashlib.sha256).hexdigest()
        else:
            ns.cookie_secret = secrets.token_urlsafe(32)
    return ns


def core_count() -> int:
    """The cores this process may run on (its CPU affinity, e.g. a container's cpuset)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover (not Linux)
        return max(1, os.cpu_count() or 1)


def memory_limit() -> int:
    """Bytes of memory this process's container may use: its cgroup's limit (v2 ``memory.max``,
    v1 ``memory.limit_in_bytes``, the smallest along its cgroup path) when there is one below
    the machine's memory, else the machine's memory."""
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover (not Linux)
        total = 2**34
    limits = [total]
    try:
        with open("/proc/self/cgroup") as f:
            lines = f.read().splitlines()
    except OSError:
        lines = []
    for line in lines:
        _, controllers, path = (line.split(":", 2) + ["", ""])[:3]
        if controllers == "":  # cgroup v2
            root, name = "/sys/fs/cgroup", "memory.max"
        elif "memory" in controllers.split(","):  # cgroup v1
            root, name = "/sys/fs/cgroup/memory", "memory.limit_in_bytes"
        else:
            continue
        parts = [p for p in path.strip("/").split("/") if p]
        for depth in range(len(parts), -1, -1):  # the process's cgroup and each parent
            try:
                with open(os.path.join(root, *parts[:depth], name)) as f:
                    text = f.read().strip()
            except OSError:
                continue
            if text.isdigit():
                limits.append(int(text))
    return min(limits)


def default_memory_budget(processes: int, limit: int | None = None) -> int:
    """The default ``--memory-budget``: ``limit`` (:func:`memory_limit`) shared by ``processes``
    server processes, less :data:`MEMORY_HEADROOM` each (at least :data:`MIN_MEMORY_BUDGET`)."""
    limit = memory_limit() if limit is None else int(limit)
    return max(MIN_MEMORY_BUDGET, limit // max(1, processes) - MEMORY_HEADROOM)


def auto_prepared_pages(budget: int) -> int:
    """``--prepared-pages auto`` for a process with memory budget ``budget`` (bytes): as many pages
    of :data:`PREPARED_PAGE_BYTES` as :data:`AUTO_PREPARED_SHARE` of the budget holds, between
    :data:`AUTO_PREPARED_MIN` and :data:`AUTO_PREPARED_MAX`."""
    fits = int(budget * AUTO_PREPARED_SHARE) // PREPARED_PAGE_BYTES
    return max(AUTO_PREPARED_MIN, min(AUTO_PREPARED_MAX, fits))


def _prepared_pages_value(raw) -> int | None:
    """``--prepared-pages``: ``None`` for ``auto``, else its whole number (0..200)."""
    text = str(raw).strip().lower()
    if text == "auto":
        return None
    try:
        value = int(text)
    except ValueError:
        raise SettingsError(f"prepared-pages = {raw!r} is not allowed: give auto or a whole number "
                            "between 0 and 200.") from None
    _check_range("prepared-pages", value, 0, 200)
    return value


def raise_open_files_limit() -> int:
    """Raise this process's ``RLIMIT_NOFILE`` soft limit to its hard limit (the workers the
    router starts inherit it); the soft limit now. A limit that cannot be raised is left."""
    try:
        import resource

        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        if hard == resource.RLIM_INFINITY or hard > soft:
            target = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
            try:
                resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            except (ValueError, OSError):
                return soft
            return target
        return soft
    except ImportError:  # pragma: no cover (not POSIX)
        return -1


def server_kwargs(s: Settings) -> dict:
    """Keyword arguments of :func:`panel.serve` for the settings ``s`` (everything but the app)."""
    kw = dict(
        port=s.port,
        address=s.address,
        websocket_origin=list(s.allow_websocket_origin),
        show=False,
        start=True,
        title="inscore: INS + Kalman filter",
        verbose=False,
        liveness=True,
        warm=True,
        check_unused_sessions_milliseconds=s.check_unused_sessions,
        unused_session_lifetime_milliseconds=s.unused_session_lifetime,
        websocket_max_message_size=s.websocket_max_message_size,
        sign_sessions=bool(s.secret_key),
        secret_key=s.secret_key.encode() if s.secret_key else None,
        generate_session_ids=True,
    )
    if s.compression:
        from .compression import transforms

        kw["transforms"] = transforms()  # Tornado's compress_response, static files gzipped once
        kw["websocket_compression_level"] = WEBSOCKET_COMPRESSION_LEVEL  # permessage-deflate
    if getattr(s, "worker_fd", None) is not None:  # a worker of the router: its own port is private
        kw["port"], kw["address"] = 0, "127.0.0.1"
    if s.prefix:
        kw["prefix"] = s.prefix
    if s.password:
        kw["basic_auth"] = s.password
        kw["cookie_secret"] = s.cookie_secret
    return kw


def healthcheck(s: Settings, timeout: float = 5.0) -> int:
    """0 if ``/liveness`` of the server with settings ``s`` answers 200 on loopback, else 1."""
    import urllib.request

    url = f"http://127.0.0.1:{s.port}{s.prefix}/liveness"
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            ok = r.status == 200
    except OSError as exc:
        print(f"inscore dashboard: {url} does not answer: {exc}", file=sys.stderr)
        return 1
    return 0 if ok else 1


def prepare_panel() -> None:
    """What every process that serves the page sets before its first session: the internals'
    fixes of Bokeh and Panel (:mod:`app.server.internals`) and no Panel notification area.

    Panel's notification area keeps a per-session view that outlives the session and with it
    the whole document (``tests/test_deploy_memory.py`` finds such a leak); the page's
    connection-lost message is a document-level JavaScript callback instead
    (:func:`app.server.banner.session_app`). Idempotent.
    """
    import panel as pn

    from .internals import (
        connected_from_the_pull,
        hide_tracebacks_from_clients,
        remember_class_answers,
        send_stranded_patches,
        serialize_set_values_only,
        skip_repeated_css_patch,
    )

    # Each is applied only on the versions it was verified against (one log line otherwise).
    hide_tracebacks_from_clients()
    connected_from_the_pull()  # a change made before Panel 1.9 has seen document_ready is sent
    send_stranded_patches()  # a patch queued while another of Panel's writers ends is sent
    skip_repeated_css_patch()  # a page prepared ahead has its stylesheets patched already
    serialize_set_values_only()  # a model's left-out defaults are not made to be dropped
    remember_class_answers()  # a new model's per-class bookkeeping is worked out once per class
    pn.config.notifications = False
    pn.config.disconnect_notification = ""


#: The lab this process serves (:func:`load_lab` sets it; :func:`current_lab` reads it).
_LAB: list = []


def load_lab(path: str = "", names: Callable[[], tuple | None] | None = None):
    """Read and check the lab this process serves, keep it for :func:`current_lab` and return it.

    Parameters
    ----------
    path : str
        A lab file (``--lab``, ``INSCORE_LAB``); empty for the shipped lab
        (:func:`inscore.lab.default_lab`).
    names : callable, optional
        Returns ``(tab titles, figure names)`` of the dashboard (or ``None``): the parser then
        checks a step's ``tab`` and ``figures`` against them (:func:`inscore.lab.parse_lab`).
        The server does not know the page; the composition root may pass this.

    Raises
    ------
    inscore.lab.LabFileError
        One sentence naming the file, the line and the field.
    """
    from inscore.lab import default_lab, read_lab

    known = names() if names is not None else None
    tabs, figures = known if known is not None else (None, None)
    lab = read_lab(path, tabs=tabs, figures=figures) if path else default_lab(tabs=tabs, figures=figures)
    _LAB[:] = [lab]
    return lab


def current_lab():
    """The :class:`inscore.lab.Lab` this process serves: the one :func:`load_lab` read at start
    (``--lab``/``INSCORE_LAB``, else the shipped lab); in a process that did not start through
    :func:`main` (``panel serve app/dashboard.py``, a test) the ``INSCORE_LAB`` file or the shipped
    lab, read on first call."""
    if not _LAB:
        load_lab(os.environ.get("INSCORE_LAB", "").strip())
    return _LAB[0]


def main(argv: list[str] | None, load_app: Callable[[], Callable[[], object]],
         worker_command: Sequence[str], lab_names: Callable[[], tuple | None] | None = None) -> int:
    """Run the server until interrupted; returns the exit code (2 for a bad setting or lab file).

    Parameters
    ----------
    argv : list of str or None
        The flags (None: ``sys.argv[1:]``).
    load_app : callable
        Returns the function that makes one session's page (a Panel viewable). Called once,
        in a process that serves, after the internals' fixes and the fault hook are in place:
        the page's modules (Panel, Bokeh) are not imported for ``--help``, ``--healthcheck``
        or the router.
    worker_command : sequence of str
        The command line, before its flags, that starts this same server in a new process
        (``python -m app``): the router's workers with ``--num-procs`` above 1.
    lab_names : callable, optional
        The dashboard's tab titles and figure names for checking the lab file (:func:`load_lab`).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        s = resolve_settings(argv)
    except SettingsError as exc:
        print(f"inscore dashboard: error: {exc}", file=sys.stderr)
        return 2
    if s.healthcheck:
        return healthcheck(s)
    raise_open_files_limit()
    from inscore.lab import LabFileError

    try:  # before any server process starts: a bad lab file stops the start (workers read it again)
        load_lab(s.lab, lab_names)
    except LabFileError as exc:
        print(f"inscore dashboard: error: {exc}", file=sys.stderr)
        return 2
    if s.num_procs > 1 and s.worker_fd is None:
        from . import router

        # each worker gets this budget (it would derive its own as if it were alone)
        # (and this many prepared pages: an auto count has taken its pages' memory from the budget)
        worker = [*worker_command, *argv, "--num-procs", "1", "--memory-budget", str(s.memory_budget),
                  "--prepared-pages", str(s.prepared_pages)]
        _exit_without_teardown(router.run(s.address, s.port, s.num_procs, worker,
                                          lambda port: _announce(s, port), prefix=s.prefix,
                                          header_timeout=float(s.header_timeout),
                                          trusted=s.trusted_proxy))

    import panel as pn

    from inscore.caches import MEMORY

    MEMORY.set_limit(s.memory_budget)  # before the first page: its run counts too
    prepare_panel()
    pn.config.autoreload = False
    # Panel's callbacks on the event loop (no thread pool of Panel's); --num-threads sizes the
    # engine's pool, where the runs and the tabs' builds go (app.server.scheduler).
    pn.config.nthreads = None
    from . import scheduler

    scheduler.configure(s.num_threads)
    fault_file = os.environ.get("INSCORE_FAULT_FILE")
    if fault_file:
        print(f"inscore dashboard: warning: test hook INSCORE_FAULT_FILE={fault_file} is set: the engine "
              "fails while that file exists.", file=sys.stderr)
        install_fault_hook(fault_file)
    app = session_app(load_app())

    kw = server_kwargs(s)
    server_ref: list = []
    from .upload import UPLOAD_PATH, upload_handler  # the recordings' streamed upload

    kw["extra_patterns"] = [(UPLOAD_PATH, upload_handler(several_processes=s.worker_fd is not None))]
    if s.password:  # before Panel's own login route, which Bokeh's server appends after these
        from .login import login_pattern

        kw["extra_patterns"].insert(0, login_pattern(s.plain_http_password, s.trusted_proxy, s.prefix))
    if s.metrics:
        kw["extra_patterns"].append((METRICS_PATH, metrics_handler(server_ref)))
    kw["start"] = False
    if s.worker_fd is not None:
        from .worker import page_log_function, report_sessions, serve_handed_connections

        chan = report_sessions(s.worker_fd, s.trusted_proxy)
        kw["log_function"] = page_log_function(chan, s.prefix, s.trusted_proxy)
    else:
        chan = None
    from .pool import dashboard_applications

    server = pn.serve(dashboard_applications(app, kw, s.prepared_pages, s.prepare_after), **kw)
    server_ref.append(server)
    # SIGTERM (docker stop) and SIGINT (Ctrl-C): stop the loop, exit 0 (asyncio's own signal
    # handling; Tornado's add_callback_from_signal is deprecated since 6.4).
    for sig in (signal.SIGTERM, signal.SIGINT):
        server.io_loop.asyncio_loop.add_signal_handler(sig, server.io_loop.stop)
    server.start()
    if chan is not None:
        serve_handed_connections(server, chan)
        print(f"inscore dashboard: worker pid {os.getpid()} ready", flush=True)
    else:
        _announce(s, server.port)
    try:
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    _exit_without_teardown(0)


def _exit_without_teardown(code: int) -> NoReturn:
    """Exit a stopped server now: run the ``atexit`` functions, flush the logs and the standard
    streams, then ``os._exit`` without the interpreter's teardown of every module and object
    (numba's, Bokeh's and Panel's included), which takes about a second per process after the
    server has stopped; the tests start and stop many servers, and ``docker stop`` waits for
    it."""
    import logging

    from .internals import run_exit_functions

    run_exit_functions()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed or broken stream: nothing more to say there
            pass
    os._exit(code)


def _announce(s: Settings, port: int) -> None:
    from .scheduler import compute_threads

    host = "localhost" if s.address in ("0.0.0.0", "127.0.0.1", "::", "") else s.address
    procs = f"{s.num_procs} processes x " if s.num_procs > 1 else ""
    print(f"inscore dashboard: open http://{host}:{port}{s.prefix}/ "
          f"(websocket origins allowed: {', '.join(s.allow_websocket_origin)}; "
          f"{procs}{compute_threads(s.num_threads)} engine threads; {s.prepared_pages} prepared pages "
          f"and a memory budget of {s.memory_budget / 2**30:.2f} GiB per process"
          f"{'; signed sessions' if s.secret_key else ''}"
          f"{'; password required' if s.password else ''}"
          f"{'; uncompressed' if not s.compression else ''})", flush=True)
