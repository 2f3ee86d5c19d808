"""The house rules the layout promises: the library is free of ROS, the private rclpy API
has one home that checks its version, no import cycle (imports inside functions count),
dependencies run one way, and no module grows past a readable size."""

import ast
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
#: No module over 450 lines.
MAX_LINES = 450



def _modules(package: str) -> list[pathlib.Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, dict[str, int]]:
    """Every project module -> {project module it imports: line of the first such import}, from
    every import statement of its source, at module level or inside a function.

    ``from P import N`` counts as importing ``P.N`` when that is a module, else ``P``; an
    import of a name below a module (``import P.M.x``) as importing ``P.M``.
    """
    paths = {_module_name(p): p for pkg in ("dualarm_sim", "dualarm_ros") for p in _modules(pkg)}
    graph = {}
    for name, path in paths.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        targets = {}
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = ".".join(package[:len(package) - node.level + 1] + [node.module or ""]).strip(".") \
                    if node.level else node.module
                found = [f"{base}.{a.name}" if f"{base}.{a.name}" in paths else base for a in node.names]
            else:
                continue
            for target in found:
                while target not in paths and "." in target:
                    target = target.rsplit(".", 1)[0]
                if target in paths and target != name:
                    targets.setdefault(target, node.lineno)
        graph[name] = targets
    return graph


def import_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def graph_closure(graph: dict[str, dict[str, int]], start: str) -> set[str]:
    """Every module ``start`` imports, directly or through others."""
    seen, todo = set(), [start]
    while todo:
        for w in graph[todo.pop()]:
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def test_the_import_graph_sees_imports_inside_functions():
    graph = import_graph()
    assert "dualarm_sim.simulation.closed_loop" in graph["dualarm_sim.simulation.simulator"]  # simulate() imports it when it runs
    assert "dualarm_ros.bag.repair" in graph["dualarm_ros.bag"]        # from .repair import ... in __init__
    assert import_cycles({"a": {"b": 1}, "b": {"c": 2}, "c": {"a": 3}, "d": {"a": 4}}) == [["a", "b", "c"]]


def test_no_import_cycle():
    """No module imports, even from inside a function, a module that imports it back."""
    graph = import_graph()
    cycles = {" <-> ".join(c): [f"{a}:{graph[a][b]} imports {b}" for a in c for b in graph[a] if b in c]
              for c in import_cycles(graph)}
    assert cycles == {}, f"import cycles: {cycles}"


@pytest.mark.parametrize("lower", ["dualarm_sim.control.signals", "dualarm_sim.reference.trajectory", "dualarm_sim.simulation.inputs"])
def test_the_reference_and_the_inputs_sit_below_the_controllers(lower):
    """What a controller reads (signals), the reference and the input pairing never import the
    controllers: the layers run from the signals up to the controller, not back."""
    assert "dualarm_sim.control.controllers" not in graph_closure(import_graph(), lower)


LAYERS = [
    ("dualarm_sim.errors", "dualarm_sim.exports", "dualarm_sim.jit", "dualarm_sim.json_text", "dualarm_sim.names",
     "dualarm_sim.ticks"),
    ("dualarm_sim.params",),
    ("dualarm_sim.cli",),
    ("dualarm_sim.model",),
    ("dualarm_sim.control",),
    ("dualarm_sim.reference",),
    ("dualarm_sim.simulation",),
    ("dualarm_sim.analysis",),
    ("dualarm_sim.drawing",),
    ("dualarm_sim.recordings",),
    ("dualarm_sim.experiments",),
    ("dualarm_sim.run", "dualarm_sim.reproduce", "dualarm_sim.replay", "dualarm_sim.study",
     "dualarm_sim.bench", "dualarm_sim.export", "dualarm_sim"),
]


def layer_of(module: str) -> int:
    """The index in :data:`LAYERS` of the longest prefix naming ``module``'s layer."""
    best = None
    for i, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and (best is None or len(name) > len(best[1])):
                best = (i, name)
    if best is None:
        raise AssertionError(f"{module} is in no layer of tests/test_layout.py LAYERS")
    return best[0]


def test_every_library_module_has_a_layer_and_imports_only_below_it():
    """The library by layer: the shared foundation < parameters < the commands' options <
    model < control < reference < simulation < analysis < drawing < recordings < experiments
    < commands; no module imports a higher layer, even
    inside a function (the package ``__init__`` of a layer imports nothing at load: its names
    are lazy)."""
    graph = import_graph()
    wrong = []
    for module in sorted(m for m in graph if m.split(".")[0] == "dualarm_sim"):
        mine = layer_of(module)
        for target, line in sorted(graph[module].items()):
            if target.split(".")[0] == "dualarm_sim" and target != "dualarm_sim" and layer_of(target) > mine:
                wrong.append(f"{module}:{line} imports {target} (layer {LAYERS[layer_of(target)][0]} above "
                             f"{LAYERS[mine][0]})")
    assert wrong == [], "\n".join(wrong)


def test_the_layer_check_catches_an_upward_import():
    assert layer_of("dualarm_sim.model.chain") < layer_of("dualarm_sim.control.law") < layer_of("dualarm_sim.run")
    assert layer_of("dualarm_sim.experiments.study.spec") == layer_of("dualarm_sim.experiments")
    with pytest.raises(AssertionError):
        layer_of("dualarm_sim_other.x")


def _under(module: str, prefixes) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


#: The launcher: what starts the nodes and watches them.
LAUNCHER = ("dualarm_ros.launch", "dualarm_ros.run_all")
#: The user's tools, each a command line of its own (a module of one is a CLI tool's module).
TOOLS = LAUNCHER + ("dualarm_ros.param", "dualarm_ros.topic", "dualarm_ros.record", "dualarm_ros.analyze",
                    "dualarm_ros.foxglove", "dualarm_ros.docgen", "dualarm_ros.bench", "dualarm_ros.perf")
#: What each group must never import, directly or through another module.
NEVER = [
    (("dualarm_ros.nodes",), LAUNCHER, "a node knows nothing of the launcher that starts it"),
    (("dualarm_ros.runtime",), TOOLS + ("dualarm_ros.nodes",), "what the nodes share sits below them and the tools"),
    (("dualarm_ros.tool",), TOOLS + ("dualarm_ros.nodes", "dualarm_ros.bag"), "what the tools share sits below them"),
    (("dualarm_ros.analysis", "dualarm_ros.compare", "dualarm_ros.animate", "dualarm_ros.bag"), TOOLS,
     "analysis and bags take nothing from a CLI tool's module"),
]


@pytest.mark.parametrize("users, forbidden, why", NEVER, ids=[n[0][0] for n in NEVER])
def test_dependencies_run_the_right_way_round(users, forbidden, why):
    graph = import_graph()
    wrong = {}
    for module in sorted(m for m in graph if _under(m, users)):
        for target in sorted(graph_closure(graph, module)):
            if _under(target, forbidden):
                direct = [f"{m}:{graph[m][target]}" for m in sorted(graph_closure(graph, module) | {module})
                          if target in graph[m]]
                wrong.setdefault(module, []).append(f"{target} (imported at {', '.join(direct)})")
    assert wrong == {}, f"{why}: {wrong}"


def test_the_library_never_imports_rclpy():
    """Importing every dualarm_sim module loads no rclpy (nor any other ROS package)."""
    names = [".".join(p.relative_to(ROOT).with_suffix("").parts) for p in _modules("dualarm_sim")]
    code = ("import importlib, sys\n"
            f"for n in {names!r}:\n"
            "    importlib.import_module(n)\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces', 'rosidl_runtime_py'))\n"
            "print(bad)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]", f"dualarm_sim imported ROS modules: {out.stdout.strip()}"


def test_only_runtime_rcl_touches_the_private_rclpy_api():
    private = re.compile(r"implementation_singleton|\.take_message\b|\bWaitSet\(")
    home = ROOT / "dualarm_ros" / "runtime" / "rcl.py"
    users = [str(p.relative_to(ROOT)) for p in _modules("dualarm_ros") + _modules("dualarm_sim")
             if p != home and private.search(p.read_text())]
    assert users == [], f"private rclpy API used outside dualarm_ros/runtime/rcl.py: {users}"
    assert private.search(home.read_text())



def _private_self_attributes(tree: ast.AST) -> dict[str, set[str]]:
    """class name -> the private attributes (``self._x``, and ``self.__x`` as Python mangles it)
    its methods use, for every class in ``tree``."""
    out = {}
    for cls in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
        attrs = out.setdefault(cls.name, set())
        for n in ast.walk(cls):
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "self":
                if n.attr.startswith("__") and not n.attr.endswith("__"):
                    attrs.add(f"_{cls.name.lstrip('_')}{n.attr}")
                elif n.attr.startswith("_") and not n.attr.startswith("__"):
                    attrs.add(n.attr)
    return out


def rclpy_private_attributes() -> dict[str, set[str]]:
    """``module.Class`` -> the private attributes rclpy's own source gives its objects, read from
    the installed rclpy (``_parameters``, ``_parameter_overrides``, ``_time_source``, ...)."""
    import importlib.util

    root = pathlib.Path(importlib.util.find_spec("rclpy").origin).parent
    out = {}
    for path in root.rglob("*.py"):
        module = ".".join(("rclpy",) + path.relative_to(root).with_suffix("").parts)
        for cls, attrs in _private_self_attributes(ast.parse(path.read_text())).items():
            out[f"{module.removesuffix('.__init__')}.{cls}"] = attrs
    return out


def private_rclpy_uses(path: pathlib.Path, private: dict[str, set[str]]) -> list[str]:
    """Where ``path`` reads or writes a private attribute of an rclpy object: ``obj._x`` (or
    ``getattr(obj, "_x")``) with ``_x`` a private attribute of some rclpy class, on anything but
    ``self``; and ``self._x`` in a subclass of an rclpy class when ``_x`` is one of that
    class's (or its rclpy bases') own."""
    import importlib
    import inspect

    every = set().union(*private.values())
    tree = ast.parse(path.read_text(), str(path))
    where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    from_rclpy = {}  # a name this file binds to an rclpy object -> its dotted name
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom) and n.module and n.module.split(".")[0] == "rclpy":
            from_rclpy.update({a.asname or a.name: f"{n.module}.{a.name}" for a in n.names})
    found = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Attribute) and n.attr in every and not (
                isinstance(n.value, ast.Name) and n.value.id in ("self", "cls")):
            found.append(f"{where}:{n.lineno}: {ast.unparse(n)}")
        elif (isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in ("getattr", "setattr", "hasattr")
              and len(n.args) > 1 and isinstance(n.args[1], ast.Constant) and n.args[1].value in every):
            found.append(f"{where}:{n.lineno}: {ast.unparse(n)}")
        elif isinstance(n, ast.ClassDef):
            theirs = set()
            for base in (ast.unparse(b) for b in n.bases):
                if base.split(".")[0] in from_rclpy:
                    module, _, name = from_rclpy[base.split(".")[0]].rpartition(".")
                    obj = getattr(importlib.import_module(module), name)
                    for part in base.split(".")[1:]:
                        obj = getattr(obj, part)
                    for klass in inspect.getmro(obj):
                        theirs |= private.get(f"{klass.__module__}.{klass.__qualname__}", set())
            mine = _private_self_attributes(n).get(n.name, set())
            found += [f"{where}: class {n.name} uses {base_attr} of its rclpy base"
                      for base_attr in sorted(mine & theirs)]
    return found


def test_the_private_attribute_scan_catches_attribute_access(tmp_path):
    private = rclpy_private_attributes()
    assert {"_parameters", "_parameter_overrides", "_descriptors", "_allow_undeclared_parameters"} \
        <= private["rclpy.node.Node"]
    assert "_Publisher__publisher" in private["rclpy.publisher.Publisher"]
    home = ROOT / "dualarm_ros" / "runtime" / "rcl.py"
    assert any("node._parameter_overrides" in u for u in private_rclpy_uses(home, private))
    assert any("pub._Publisher__publisher" in u for u in private_rclpy_uses(home, private))
    fake = tmp_path / "fake.py"
    fake.write_text("from rclpy.node import Node\n\n\nclass N(Node):\n    def f(self, other):\n"
                    "        return self._parameters, self._mine, getattr(other, '_descriptors')\n")
    assert sorted(private_rclpy_uses(fake, private)) == [f"{fake}: class N uses _parameters of its rclpy base",
                                                         f"{fake}:6: getattr(other, '_descriptors')"]


def test_only_runtime_rcl_touches_private_attributes_of_rclpy_objects():
    """Reading or writing rclpy's private attributes (a Node's ``_parameters``, a publisher's
    handle, ...) happens in runtime/rcl.py, which checks the rclpy series, and nowhere else."""
    private = rclpy_private_attributes()
    home = ROOT / "dualarm_ros" / "runtime" / "rcl.py"
    users = [u for p in _modules("dualarm_ros") + _modules("dualarm_sim") if p != home
             for u in private_rclpy_uses(p, private)]
    assert users == [], f"private attributes of rclpy objects used outside dualarm_ros/runtime/rcl.py: {users}"


def _environment_reads(tree: ast.AST):
    """``(node, inside a function)`` for every ``os.environ``, ``os.getenv`` and ``environ``
    in ``tree``."""
    def walk(node, in_function):
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if (isinstance(child, ast.Attribute) and child.attr in ("environ", "getenv")
                    and isinstance(child.value, ast.Name) and child.value.id == "os") or (
                    isinstance(child, ast.Name) and child.id in ("environ", "getenv")):
                yield child, in_function
            yield from walk(child, inner)

    yield from walk(tree, False)


def test_nothing_reads_the_environment_at_import():
    """An environment variable is read when a function runs (a process's start, a command's
    main), never when a module is imported: importing a module must not fix a behaviour."""
    found = [f"{p.relative_to(ROOT)}:{n.lineno}" for p in _modules("dualarm_sim") + _modules("dualarm_ros")
             for n, in_function in _environment_reads(ast.parse(p.read_text())) if not in_function]
    assert found == [], f"the environment read at import: {found}"


def test_the_levers_are_read_in_one_place():
    """The benchmark's and the launcher's levers (DUALARM_GC, DUALARM_WAKE_EARLY_US, ...) are read
    by runtime/levers.py only; elsewhere a process gets them as arguments. (The launcher sets
    some for its children: writing them is not reading.)"""
    from dualarm_ros.runtime.levers import NAMES

    home = ROOT / "dualarm_ros" / "runtime" / "levers.py"
    found = []
    for p in _modules("dualarm_sim") + _modules("dualarm_ros"):
        if p == home:
            continue
        for n in ast.walk(ast.parse(p.read_text())):
            key = None
            if isinstance(n, ast.Subscript) and isinstance(n.ctx, ast.Load) and isinstance(n.slice, ast.Constant):
                key = n.slice.value
            elif isinstance(n, ast.Call) and n.args and isinstance(n.args[0], ast.Constant) and (
                    isinstance(n.func, ast.Attribute) and n.func.attr in ("get", "getenv", "pop")):
                key = n.args[0].value
            if key in NAMES:
                found.append(f"{p.relative_to(ROOT)}:{n.lineno}: {ast.unparse(n)}")
    assert found == [], f"levers read outside dualarm_ros/runtime/levers.py: {found}"


#: Methods a library calls by their name (argparse, PyYAML's dumper, foxglove-sdk's listener,
#: rclpy's Waitable).
HOOKS = {"_get_help_string", "ignore_aliases", "on_subscribe", "on_unsubscribe", "on_get_parameters",
         "on_set_parameters", "can_execute", "beginning_execution", "ending_execution", "has_entity", "add_entity"}


def _named_in_code(paths) -> set[str]:
    """Every name the code uses: names, attributes, imports, and the words of its strings
    (code run as ``python -c``, names given to getattr), docstrings left out."""
    word = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
    used = set()
    for path in paths:
        tree = ast.parse(path.read_text())
        docs = {id(b.body[0].value) for b in ast.walk(tree)
                if isinstance(b, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                and b.body and isinstance(b.body[0], ast.Expr) and isinstance(b.body[0].value, ast.Constant)}
        for n in ast.walk(tree):
            if isinstance(n, ast.Name):
                used.add(n.id)
            elif isinstance(n, ast.Attribute):
                used.add(n.attr)
            elif isinstance(n, ast.alias):
                used.add(n.name.split(".")[-1])
            elif isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs:
                used.update(word.findall(n.value))
    return used


def test_no_function_is_defined_and_never_used():
    """A function, class or method that no code or test uses (console scripts count) is dead
    code, as ``study.spec.scenario_of`` and ``rcl.SourceTaker.sequence_number`` were."""
    code = _modules("dualarm_sim") + _modules("dualarm_ros")
    used = _named_in_code(code + sorted((ROOT / "tests").rglob("*.py")))
    used |= set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", (ROOT / "pyproject.toml").read_text()))
    dead = []
    for p in code:
        tree = ast.parse(p.read_text())
        defs = [n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
        defs += [m for c in tree.body if isinstance(c, ast.ClassDef) for m in c.body if isinstance(m, ast.FunctionDef)]
        dead += [f"{p.relative_to(ROOT)}:{n.lineno} {n.name}" for n in defs
                 if not n.name.startswith("__") and n.name not in HOOKS and n.name not in used]
    assert dead == [], f"defined and never used: {dead}"

def test_the_rclpy_version_check_refuses_another_series():
    from dualarm_ros.runtime.rcl import RCLPY_SERIES, UnsupportedRclpy, check_version

    check_version(".".join(str(p) for p in RCLPY_SERIES) + ".9")
    for other in ("8.0.0", "7.2.1", "6.9.0", "rolling"):
        with pytest.raises(UnsupportedRclpy, match=rf"rclpy {re.escape(other)} is installed.*written for rclpy 7\.1\.x"):
            check_version(other)


@pytest.mark.parametrize("package", ["dualarm_sim", "dualarm_ros", "benchmarks"])
def test_no_module_is_over_450_lines(package):
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in _modules(package)}
    long = {name: n for name, n in sizes.items() if n > MAX_LINES}
    assert long == {}, f"split these by concern (at most {MAX_LINES} lines): {long}"


def test_no_module_is_named_for_common_things():
    vague = {"common", "utils", "util", "helpers", "misc"}
    found = [str(p.relative_to(ROOT)) for p in _modules("dualarm_ros") + _modules("dualarm_sim") if p.stem in vague]
    assert found == []
