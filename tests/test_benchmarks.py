"""The benchmarks still import what they time (``make bench`` is not run by ``make test``)."""

from __future__ import annotations

import ast
import importlib
import importlib.util
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("bench_*.py"))


@pytest.mark.parametrize("path", BENCHMARKS, ids=lambda p: p.stem)
def test_every_screwsight_name_a_benchmark_imports_exists(path):
    # The imports sit inside main() (heavy modules load only when a benchmark runs): read them from the source.
    missing = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("screwsight"):
            mod = importlib.import_module(node.module)
            for a in node.names:
                is_submodule = hasattr(mod, "__path__") and importlib.util.find_spec(f"{node.module}.{a.name}")
                if not hasattr(mod, a.name) and not is_submodule:
                    missing.append(f"{node.module}.{a.name}")
    assert not missing, f"{path.name}: {', '.join(missing)}"
