"""The Docker image runs what CI runs: the Dockerfile's install and serve lines are parsed and
compared with .ci/run and the README's first command; the pins carry the bokeh origin fix;
the serve command's settings resolve from environment and flags with safe defaults.

No Docker engine runs here, so the image's steps are proven by CI running the same commands
(.ci/run starts the README's first command and waits for /liveness).
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from support.server import INSCORE, ONE_PROCESS, ROOT, ServerProcess, free_port, stop_as_docker_does

from app.server import serve

MIN_BOKEH = (3, 8, 2)  # CVE-2026-21883: websocket Origin check


def dockerfile_instructions(path: Path = ROOT / "Dockerfile") -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of a Dockerfile, line continuations joined, comments dropped."""
    out, buf = [], ""
    for line in path.read_text().splitlines():
        s = line.strip()
        if not buf and (not s or s.startswith("#")):
            continue
        if s.endswith("\\"):
            buf += s[:-1] + " "
            continue
        buf += s
        word, _, rest = buf.partition(" ")
        out.append((word.upper(), rest.strip()))
        buf = ""
    return out


def exec_form(args: str) -> list[str]:
    """The argv of an exec-form (JSON array) CMD/HEALTHCHECK CMD."""
    argv = json.loads(args)
    assert isinstance(argv, list) and all(isinstance(a, str) for a in argv), args
    return argv


def readme_first_command() -> tuple[str, str]:
    """The README's first command: (install part, serve part)."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S).group(1)
    first = block.strip().splitlines()[0].split("#")[0].strip()
    install, serve_cmd = (p.strip() for p in first.split("&&"))
    return install, serve_cmd


def ci_lines() -> list[str]:
    """The non-comment lines of .ci/run."""
    return [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()
            if ln.strip() and not ln.strip().startswith("#")]


def test_dockerfile_runs_the_same_install_and_serve_command_as_ci():
    ins = dockerfile_instructions()
    assert ins[0] == ("FROM", "python:3.11-slim"), ins[0]
    workdir = [a for i, a in ins if i == "WORKDIR"][-1]
    install, serve_cmd = readme_first_command()
    assert install == "bash scripts/install.sh" and serve_cmd == ".venv/bin/inscore dashboard"
    runs = [a for i, a in ins if i == "RUN"]
    assert install in runs, f"the Dockerfile does not RUN {install!r}: {runs}"
    # CI runs the same install (and the test variant of it) and starts the same serve command.
    lines = ci_lines()
    assert install in lines
    assert any(ln.startswith("bash scripts/install.sh --test") for ln in lines)
    assert any(ln.startswith(serve_cmd + " ") or ln == serve_cmd for ln in lines), lines
    # CMD: exec form, the same command, resolved against WORKDIR.
    cmd = exec_form([a for i, a in ins if i == "CMD"][-1])
    prog = Path(cmd[0])
    rel = prog.relative_to(workdir) if prog.is_absolute() else prog
    assert shlex.join([str(rel), *cmd[1:]]) == serve_cmd
    # The settings come from the environment, so the CMD carries no flags.
    assert cmd[1:] == ["dashboard"]


def test_dockerfile_image_rules():
    ins = dockerfile_instructions()
    env = " ".join(a for i, a in ins if i == "ENV")
    assert "PYTHONUNBUFFERED=1" in env
    assert re.search(r"NUMBA_CACHE_DIR=(\S+)", env)
    cache = re.search(r"NUMBA_CACHE_DIR=(\S+)", env).group(1)
    assert "INSCORE_ADDRESS=0.0.0.0" in env  # inside a container the server must listen on all
    users = [a for i, a in ins if i == "USER"]
    assert users and users[-1] not in ("root", "0"), users
    # The user owns the numba cache, created before the install that warms it as that user.
    idx_install = [k for k, (i, a) in enumerate(ins) if i == "RUN" and a == "bash scripts/install.sh"][0]
    user_at_install = [a for i, a in ins[:idx_install] if i == "USER"][-1]
    assert user_at_install == users[-1]
    assert any(i == "RUN" and cache in a and f"-o {users[-1]}" in a for i, a in ins[:idx_install])
    # The install script compiles the kernels (numba cache warmed at build time) from the pins
    # of the Python it runs on (constraints/py3.X.txt).
    script = (ROOT / "scripts" / "install.sh").read_text()
    assert 'constraints="constraints/py$ver.txt"' in script and '-c "$constraints"' in script
    last = [ln for ln in script.splitlines() if ln.strip() and not ln.startswith("#")][-1]
    assert last.startswith('"$vpy" -c') and "import inscore" in last, last
    health = [a for i, a in ins if i == "HEALTHCHECK"]
    assert len(health) == 1
    hc = exec_form(health[0].split("CMD", 1)[1].strip())
    assert hc[1:] == ["dashboard", "--healthcheck"] and hc[0] == exec_form(
        [a for i, a in ins if i == "CMD"][-1])[0]
    # One server process: no process manager, no --num-procs.
    assert not any(w in (ROOT / "Dockerfile").read_text() for w in ("supervisord", "num-procs", "gunicorn"))
    ignore = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignore and ".git" in ignore


def test_healthcheck_command_checks_liveness():
    port = free_port()
    argv = [str(INSCORE), "dashboard", "--healthcheck", "--port", str(port)]
    down = subprocess.run(argv, capture_output=True, text=True, timeout=30)
    assert down.returncode == 1 and "liveness" in down.stderr
    with ServerProcess(*ONE_PROCESS, port=port, metrics=False) as s:  # (.ci/run checks the default server)
        up = subprocess.run(argv, capture_output=True, text=True, timeout=30)
        code = stop_as_docker_does(s)  # and the image's stop: exit 0 (app.server.serve skips the teardown)
        log = s.log()
    assert up.returncode == 0, up.stderr
    assert code == 0 and "inscore dashboard: open http://" in log, log[-2000:]


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(p) for p in re.findall(r"\d+", text)[:3])


def test_bokeh_is_pinned_with_the_origin_check_fix():
    lock = ROOT / "constraints" / f"py{sys.version_info.major}.{sys.version_info.minor}.txt"
    pins = dict(ln.split("==") for ln in lock.read_text().split() if "==" in ln)
    assert _version(pins["bokeh"]) >= MIN_BOKEH, pins["bokeh"]
    pyproject = (ROOT / "pyproject.toml").read_text()
    m = re.search(r'"bokeh>=([\d.]+)[,"]', pyproject)
    assert m and _version(m.group(1)) >= MIN_BOKEH
    import bokeh

    assert _version(bokeh.__version__) >= MIN_BOKEH and bokeh.__version__ == pins["bokeh"]


# -- settings ---------------------------------------------------------------------------------

def test_defaults_are_safe():
    s = serve.resolve_settings([], env={})
    assert s.port == 5006 and s.address == "127.0.0.1"
    assert s.allow_websocket_origin == ["localhost:5006", "127.0.0.1:5006"]
    kw = serve.server_kwargs(s)
    assert "*" not in kw["websocket_origin"]
    assert kw["liveness"] is True and kw["sign_sessions"] is False and "basic_auth" not in kw
    assert not any(k in kw for k in ("autoreload", "dev", "num_procs"))
    assert kw["websocket_max_message_size"] <= 1 << 20
    assert kw["check_unused_sessions_milliseconds"] > 0 and kw["unused_session_lifetime_milliseconds"] > 0


def test_environment_sets_and_flags_override():
    env = {"INSCORE_PORT": "7000",
           "INSCORE_ALLOW_WEBSOCKET_ORIGIN": "class.example.org, class.example.org:8443",
           "INSCORE_NUM_THREADS": "8", "INSCORE_UNUSED_SESSION_LIFETIME": "5000",
           "BOKEH_SECRET_KEY": "k" * 40, "INSCORE_PASSWORD": "lab2"}
    s = serve.resolve_settings([], env=env)
    assert s.port == 7000 and s.num_threads == 8 and s.unused_session_lifetime == 5000
    assert s.allow_websocket_origin == ["class.example.org", "class.example.org:8443"]
    kw = serve.server_kwargs(s)
    assert kw["sign_sessions"] is True and kw["secret_key"] == b"k" * 40
    assert kw["basic_auth"] == "lab2" and kw["cookie_secret"]
    s2 = serve.resolve_settings(["--port", "7001", "--num-threads", "2"], env=env)
    assert s2.port == 7001 and s2.num_threads == 2
    # The default origin follows the port.
    assert serve.resolve_settings(["--port", "7002"], env={}).allow_websocket_origin[0] == "localhost:7002"


@pytest.mark.parametrize("argv, env, words", [
    (["--port", "0"], {}, ["port", "between 1 and 65535"]),
    ([], {"INSCORE_NUM_THREADS": "many"}, ["INSCORE_NUM_THREADS", "whole number"]),
    ([], {"BOKEH_SECRET_KEY": "short"}, ["BOKEH_SECRET_KEY", "at least 32"]),
    (["--websocket-max-message-size", "10"], {}, ["websocket-max-message-size", "between"]),
])
def test_bad_settings_name_the_setting_and_range(argv, env, words):
    with pytest.raises(serve.SettingsError) as e:
        serve.resolve_settings(argv, env=env)
    for w in words:
        assert w in str(e.value)


def test_bad_setting_exits_2_with_a_sentence():
    r = subprocess.run([sys.executable, "-m", "inscore.cli", "dashboard", "--port", "99999"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "between 1 and 65535" in r.stderr and "Traceback" not in r.stderr
