"""The engine's layout rules: no private name crosses a module, no module over ~400 lines."""

from __future__ import annotations

import ast
import pathlib

import inscore

ROOT = pathlib.Path(inscore.__file__).parent


def _modules():
    return sorted(p for p in ROOT.rglob("*.py") if "__pycache__" not in p.parts)


def test_no_private_name_is_imported_across_modules():
    bad = []
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                bad += [f"{path.relative_to(ROOT)}: from {node.module} import {a.name}"
                        for a in node.names if a.name.startswith("_") and a.name != "__version__"]
    assert not bad, bad


def test_the_kalman_package_keeps_the_old_names():
    import inscore.kalman as kal

    for name in ("CovarianceSequence", "covariance_sequence", "predict", "update", "reference_filter",
                 "is_block_model", "clear_cache", "BLOCKS"):
        assert hasattr(kal, name), name
    assert kal.covariance_sequence is kal.sequence.covariance_sequence
    assert kal.reference_filter is kal.reference.reference_filter
    assert kal.state_loop is kal.kernels.state_loop


def test_no_engine_module_is_over_about_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in _modules() if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long


def test_the_scenario_module_keeps_the_old_names():
    """scenario.py was split by job (values.py: state names and checks; tuning.py: Tuning)."""
    import inscore.scenario as scm

    for name in ("MAX_STEPS", "STATE_NAMES", "STATE_UNITS", "Scenario", "Tuning", "bytes_per_step",
                 "euler_variance_inflation", "DISCRETIZATIONS"):
        assert hasattr(scm, name), name
    assert scm.Tuning is inscore.Tuning and scm.STATE_NAMES is inscore.STATE_NAMES
    assert scm.Tuning.__module__ == "inscore.tuning"


def test_the_sweep_package_keeps_the_old_names():
    import inscore.sweep as sw

    for name in ("FIELDS", "METRIC_COLUMNS", "SweepPlan", "SweepPoint", "SweepResult", "evaluate_point",
                 "main", "parse_grid", "parse_set", "plan_sweep", "read_sweep", "run_sweep", "FieldInfo",
                 "build_parser", "_row_key", "row_key"):
        assert hasattr(sw, name), name
    assert sw._row_key is sw.row_key
