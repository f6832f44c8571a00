"""The caches' shared memory budget (inscore.caches) and the dashboard's refusal of a run that
does not fit it (app.page.results.compute)."""

from __future__ import annotations

import gc

import numpy as np
import pytest

from inscore.caches import (
    MEMORY,
    BudgetExceeded,
    ByteLRU,
    MemoryBudget,
    nbytes_of,
    parse_bytes,
    sized_lru_cache,
)

MIB = 2**20


def test_alone_each_cache_keeps_its_own_size():
    budget = MemoryBudget()
    c = ByteLRU(max_bytes=10 * MIB, max_entries=100, name="a", budget=budget)
    c.put("big", b"", 6 * MIB)  # over half of its size: not kept
    assert c.get("big") is None and len(c) == 0
    for i in range(4):
        c.put(i, i, 3 * MIB)
    assert len(c) == 3 and c.get(0) is None and c.nbytes == 9 * MIB  # the oldest went
    assert budget.snapshot()["caches"] == {"a": 9 * MIB}
    with budget.reserve(10**12):  # no limit: nothing is refused
        assert budget.run_bytes() == 10**12
    assert budget.run_bytes() == 0


def test_under_a_limit_the_caches_share_it_least_recently_used_first():
    budget = MemoryBudget(limit=40 * MIB)
    a = ByteLRU(max_bytes=MIB, max_entries=100, name="a", budget=budget)  # own sizes do not apply
    b = ByteLRU(max_bytes=MIB, max_entries=100, name="b", budget=budget)
    a.put("a1", 1, 10 * MIB)
    b.put("b1", 2, 10 * MIB)
    a.put("a2", 3, 10 * MIB)
    assert a.get("a1") == 1  # a1 is now more recent than b1
    b.put("b2", 4, 10 * MIB)  # 40 MiB: all fit
    a.put("a3", 5, 5 * MIB)  # 45 MiB: the least recently used entry (b1) goes
    assert b.get("b1") is None and [a.get(k) for k in ("a1", "a2", "a3")] == [1, 3, 5] and b.get("b2") == 4
    assert budget.cache_bytes() == 35 * MIB
    b.put("b3", 5, 11 * MIB)  # over a quarter of the limit: never kept
    assert b.get("b3") is None
    # a run's reservation evicts caches; runs are never evicted for caches
    r = budget.reserve(30 * MIB)
    assert budget.cache_bytes() <= 10 * MIB
    a.put("a4", 6, 10 * MIB)
    assert budget.cache_bytes() + budget.run_bytes() <= 40 * MIB
    with pytest.raises(BudgetExceeded) as e:
        budget.reserve(20 * MIB)
    assert e.value.needed == 20 * MIB and e.value.free == 10 * MIB
    assert isinstance(e.value, MemoryError)
    r.release()
    assert budget.free_for_runs() == 40 * MIB


def test_a_held_reservation_lasts_as_long_as_its_owner():
    budget = MemoryBudget(limit=100 * MIB)

    class Owner:
        pass

    owner = Owner()
    with budget.reserve(60 * MIB) as r:
        r.hold(owner)
    assert budget.run_bytes() == 60 * MIB  # held past the with block
    with pytest.raises(BudgetExceeded):
        budget.reserve(60 * MIB)
    cycle = Owner()
    cycle.me = cycle  # freed only by the garbage collector, which a refused reservation runs
    with budget.reserve(30 * MIB) as r2:
        r2.hold(cycle)
    del owner, cycle
    budget._collected = -1e9
    with budget.reserve(90 * MIB):
        pass
    with budget.reserve(10**12, check=False):  # counted, never refused
        assert budget.free_for_runs() == 0
    assert budget.run_bytes() == 0


def test_a_function_cache_is_counted_and_cleared_last():
    budget = MemoryBudget(limit=10 * MIB)
    calls = []

    @sized_lru_cache("f", maxsize=8, entry_bytes=MIB, budget=budget)
    def f(x):
        calls.append(x)
        return x

    c = ByteLRU(max_bytes=MIB, max_entries=10, name="c", budget=budget)
    for i in range(3):
        f(i)
    c.put("x", 1, 2 * MIB)
    assert budget.snapshot()["caches"] == {"f": 3 * MIB, "c": 2 * MIB}
    budget.reserve(6 * MIB)  # 11 MiB held: the ByteLRU goes first, then the function cache
    assert c.get("x") is None and f.cache_info().currsize == 3
    budget.reserve(2 * MIB)
    assert f.cache_info().currsize == 0 and budget.cache_bytes() == 0


def test_sizes_and_amounts():
    assert nbytes_of((np.zeros(10), {"a": np.zeros((2, 5))}, b"abc", "text")) == 163
    assert parse_bytes("1.5G") == 3 * 2**29 and parse_bytes("512M") == 512 * MIB
    assert parse_bytes("2GiB") == 2**31 and parse_bytes("800mb") == 800 * MIB and parse_bytes("1e9") == 10**9
    for bad in ("lots", "-1G", "1P", ""):
        with pytest.raises(ValueError, match="amount of memory"):
            parse_bytes(bad)


def test_the_default_budget_follows_the_memory_limit_and_the_processes():
    from app.server import serve

    assert serve.default_memory_budget(2, limit=4 * 2**30) == 2 * 2**30 - serve.MEMORY_HEADROOM
    assert serve.default_memory_budget(64, limit=2**30) == serve.MIN_MEMORY_BUDGET
    assert 0 < serve.memory_limit()
    s = serve.resolve_settings(["--num-procs", "2", "--prepared-pages", "20"], env={})
    assert s.memory_budget == serve.default_memory_budget(2)
    env = {"INSCORE_MEMORY_BUDGET": "1.5G", "INSCORE_PREPARED_PAGES": "20"}
    assert serve.resolve_settings([], env=env).memory_budget == 3 * 2**29
    with pytest.raises(serve.SettingsError, match="memory-budget"):
        serve.resolve_settings(["--memory-budget", "1M"], env={})


def test_auto_prepared_pages_follow_the_budget_and_take_their_memory_from_it():
    from app.server import serve

    page = serve.PREPARED_PAGE_BYTES
    assert serve.auto_prepared_pages(serve.MIN_MEMORY_BUDGET) == serve.AUTO_PREPARED_MIN  # never fewer
    assert serve.auto_prepared_pages(int(1.5 * 2**30)) == int(1.5 * 2**30 / 8) // page == 38
    assert serve.auto_prepared_pages(64 * 2**30) == serve.AUTO_PREPARED_MAX  # never more
    two = ["--num-procs", "2", "--memory-budget", "1.5G"]
    s = serve.resolve_settings(two, env={})  # auto: the default
    assert s.prepared_pages == 38 and s.memory_budget == int(1.5 * 2**30) - (38 - 20) * page
    s = serve.resolve_settings(two, env={"INSCORE_PREPARED_PAGES": "7"})
    assert s.prepared_pages == 7 and s.memory_budget == int(1.5 * 2**30)  # a number leaves the budget
    small = ["--prepared-pages", "Auto", "--memory-budget", "100M"]
    assert serve.resolve_settings(small, env={}).prepared_pages == 20
    for bad, words in (("lots", "auto or a whole number"), ("201", "between 0 and 200")):
        with pytest.raises(serve.SettingsError, match=words):
            serve.resolve_settings(["--prepared-pages", bad], env={})


@pytest.fixture
def small_budget():
    old = MEMORY.limit
    MEMORY.set_limit(200 * MIB)
    try:
        yield MEMORY
    finally:
        MEMORY.set_limit(old)


def test_a_run_that_does_not_fit_is_refused_before_it_starts(small_budget, monkeypatch):
    import inscore
    from app.page import results
    from inscore.fields import FIELDS

    values = {n: (tuple(f.default) if f.kind == "range" else f.default) for n, f in FIELDS.items()}
    gc.collect()
    before = small_budget.run_bytes()
    r = results.compute(values)
    assert small_budget.run_bytes() == before + results.run_bytes(r.scenario.n_steps)
    started = []
    monkeypatch.setattr(inscore, "simulate", lambda *a, **k: started.append(1))
    with pytest.raises(inscore.InscoreValueError) as e:
        results.compute(dict(values, duration=5000.0, h=0.01))
    assert started == []
    msg = str(e.value)
    assert "500,001 steps needs ~321 MB" in msg and "free for runs now" in msg
    assert "shorten duration or raise h" in msg
    monkeypatch.undo()
    r2 = results.compute(dict(values, seed=2), previous=r)  # replaces r: its bytes go with it
    del r
    gc.collect()
    assert small_budget.run_bytes() == before + results.run_bytes(r2.scenario.n_steps)
    del r2
    gc.collect()
    assert small_budget.run_bytes() == before
