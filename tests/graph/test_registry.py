"""Node discovery through the ``usdretarget.nodes`` entry-point group: built-ins and a third-party plugin."""

import shutil
import sys
import tomllib
from pathlib import Path

import pytest

from usdretarget.graph import ENTRY_POINT_GROUP, Node, NodeRegistry, Port, discover, graph_from_spec, validate_graph
from usdretarget.graph.registry import node_classes

PLUGIN = Path(__file__).parent / "plugin_pkg"


def install_plugin(site: Path) -> None:
    """Install tests/graph/plugin_pkg into ``site`` the way a wheel install lays it out: the package folder and a
    ``.dist-info`` with METADATA and entry_points.txt built from the plugin's own pyproject."""
    meta = tomllib.loads((PLUGIN / "pyproject.toml").read_text())["project"]
    shutil.copytree(PLUGIN / "usdretarget_testplugin", site / "usdretarget_testplugin")
    dist = site / f"usdretarget_testplugin-{meta['version']}.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {meta['name']}\nVersion: {meta['version']}\n")
    lines = []
    for group, eps in meta["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{name} = {value}" for name, value in eps.items()]
    (dist / "entry_points.txt").write_text("\n".join(lines) + "\n")


@pytest.fixture
def plugin_site(tmp_path, monkeypatch):
    site = tmp_path / "site"
    site.mkdir()
    install_plugin(site)
    monkeypatch.syspath_prepend(str(site))
    yield site
    sys.modules.pop("usdretarget_testplugin", None)


def test_builtin_entry_point_is_declared():
    import importlib.metadata

    eps = {ep.name: ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
    assert eps.get("builtin") == "usdretarget_nodes"


def test_third_party_plugin_is_discovered(plugin_site):
    reg = discover()
    assert "testplugin.ScaleArray" in reg, list(reg)
    cls = reg["testplugin.ScaleArray"]
    assert cls.version == 3 and "testplugin" in reg.sources["testplugin.ScaleArray"]
    g = validate_graph(graph_from_spec({"S": {"type": "testplugin.ScaleArray", "inputs": {"values": [1.0, 2.0]}}}), reg)
    from usdretarget.graph import EvalContext, evaluate

    assert list(evaluate(g, EvalContext()).value("/Graph/S", "values")) == [2.0, 4.0]


def test_plugin_gone_after_uninstall(tmp_path, monkeypatch):
    site = tmp_path / "site2"
    site.mkdir()
    install_plugin(site)
    monkeypatch.syspath_prepend(str(site))
    assert "testplugin.ScaleArray" in discover()
    monkeypatch.undo()
    sys.modules.pop("usdretarget_testplugin", None)
    assert "testplugin.ScaleArray" not in discover()


def test_broken_plugin_is_logged_and_skipped(tmp_path, monkeypatch, caplog):
    site = tmp_path / "site3"
    (site / "broken-0.1.dist-info").mkdir(parents=True)
    (site / "broken-0.1.dist-info" / "METADATA").write_text("Metadata-Version: 2.1\nName: broken\nVersion: 0.1\n")
    (site / "broken-0.1.dist-info" / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nbroken = no_such_module_xyz\n")
    monkeypatch.syspath_prepend(str(site))
    reg = discover()
    assert "no_such_module_xyz" in caplog.text
    assert isinstance(reg, NodeRegistry)


def test_duplicate_type_names_refused():
    class A(Node):
        type_name = "dup"

    class B(Node):
        type_name = "dup"

    reg = NodeRegistry()
    reg.register(A)
    with pytest.raises(ValueError, match="already registered"):
        reg.register(B)


def test_node_classes_from_module_class_and_callable():
    import types

    class N(Node):
        type_name = "m.N"
        inputs = (Port("x", "double", 1.0, doc="a number"),)

    mod = types.ModuleType("m")
    mod.NODE_TYPES = [N]
    assert node_classes(mod) == [N] and node_classes(N) == [N] and node_classes(lambda: [N]) == [N]
    with pytest.raises(ValueError):
        node_classes(42)
    assert "x: double = 1.0  - a number" in N.describe()
