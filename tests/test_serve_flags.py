"""The table of the dashboard server's settings is made from the definitions its parser is built
of (:func:`app.server.serve.flag_table`): one row per flag of ``inscore dashboard --help`` and per
environment-only setting, each with its environment variable and default."""

from __future__ import annotations

import re

from app.server import serve


def rows() -> list[list[str]]:
    lines = serve.flag_table().splitlines()
    assert lines[0] == "| flag | environment variable | default | what |" and set(lines[1]) <= set("|- ")
    return [[c.strip() for c in line.strip("|").split(" | ")] for line in lines[2:]]


def test_the_table_has_a_row_for_every_flag_of_the_help_and_nothing_else():
    help_flags = set(re.findall(r"--[a-z][a-z-]+", serve.build_parser().format_help())) - {"--help"}
    table_flags = {r[0].strip("`") for r in rows() if r[0]}
    assert table_flags == help_flags and "--port" in table_flags and "--no-compression" in table_flags


def test_every_row_names_its_environment_variable_and_default_as_the_settings_use_them():
    by_flag = {r[0].strip("`"): r for r in rows() if r[0]}
    assert by_flag["--port"][1:3] == ["`INSCORE_PORT`", str(serve.DEFAULT_PORT)]
    assert by_flag["--prepared-pages"][2] == str(serve.DEFAULT_PREPARED_PAGES)
    env = {"INSCORE_PORT": "6001", "INSCORE_PREPARED_PAGES": "3"}
    got = serve.resolve_settings([], env)
    assert (got.port, got.prepared_pages) == (6001, 3)  # the variables the table names are the ones read
    secrets = {r[1].strip("`") for r in rows() if not r[0]}
    assert {"BOKEH_SECRET_KEY", "INSCORE_PASSWORD", "INSCORE_COOKIE_SECRET"} <= secrets
    assert all(len(r) == 4 and r[3] for r in rows())  # every row says what it does


def test_prepare_after_is_read_from_its_flag_or_variable_and_checked():
    """``--prepare-after`` (``INSCORE_PREPARE_AFTER``): seconds of quiet before the pool builds
    pages again; its default is the pool's own, and a bad value is one sentence naming it."""
    import pytest

    from app.server import pool

    assert serve.resolve_settings([], {}).prepare_after == serve.DEFAULT_PREPARE_AFTER_S == pool.QUIET_S
    assert serve.resolve_settings([], {"INSCORE_PREPARE_AFTER": "1.5"}).prepare_after == 1.5
    flag_wins = serve.resolve_settings(["--prepare-after", "0.5"], {"INSCORE_PREPARE_AFTER": "9"})
    assert flag_wins.prepare_after == 0.5
    for env in ({"INSCORE_PREPARE_AFTER": "0"}, {"INSCORE_PREPARE_AFTER": "1e4"}):
        with pytest.raises(serve.SettingsError, match=r"prepare-after = .* between 0.2 and 600"):
            serve.resolve_settings([], env)
    with pytest.raises(serve.SettingsError, match=r"INSCORE_PREPARE_AFTER = 'soon' is not allowed"):
        serve.resolve_settings([], {"INSCORE_PREPARE_AFTER": "soon"})
