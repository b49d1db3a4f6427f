"""No function over 80 lines of body (its docstring not counted) unless its docstring says
why it is kept whole ("Long, and kept whole: …"), and at most six such (issue 43)."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIMIT, EXCEPTIONS = 80, 6


def long_functions():
    for top in ("rbrc_cosim", "identification"):
        for path in sorted((ROOT / top).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                doc = ast.get_docstring(node)
                first = node.body[1] if doc is not None and len(node.body) > 1 \
                    else node.body[0]
                if node.end_lineno - first.lineno + 1 > LIMIT:
                    yield f"{path.relative_to(ROOT)}:{node.lineno} {node.name}", doc or ""


def test_long_functions_are_few_and_say_why():
    found = list(long_functions())
    unexplained = [name for name, doc in found if "Long, and kept whole:" not in doc]
    assert not unexplained, f"over {LIMIT} lines without saying why: {unexplained}"
    assert len(found) <= EXCEPTIONS, [name for name, _ in found]


def test_no_module_over_600_lines():
    big = [str(p.relative_to(ROOT)) for top in ("rbrc_cosim", "identification")
           for p in (ROOT / top).rglob("*.py") if len(p.read_text().splitlines()) > 600]
    assert not big, big
