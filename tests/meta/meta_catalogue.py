"""A catalogue of wrong implementations: the mistakes students really make, at least three per question.

The entries live in ``mutants/qN.py``, one module per question. Each ``Mutant`` edits the reference solution's
text inside a student part, or replaces whole functions (or methods, ``Class.method``) with a wrong version;
``build`` writes a submission directory holding the mutated module and the reference's other modules.
The meta-tests grade each one and require it to lose points on its own question and only there.
"""

from __future__ import annotations

import ast
import os
import shutil
import textwrap

from mutants import Mutant, load

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SOLUTIONS = os.path.join(REPO, "solutions")


def _span(source: str, target: str) -> tuple[int, int, str]:
    """Lines ``[start, end)`` of function ``target`` (``Class.method`` allowed) in ``source``, and its indent."""
    tree = ast.parse(source)
    parts = target.split(".")
    body, indent = tree.body, ""
    node = None
    for depth, name in enumerate(parts):
        node = next(
            (
                n
                for n in body
                if isinstance(n, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)) and n.name == name
            ),
            None,
        )
        if node is None:
            raise KeyError(f"{target} not found")
        if depth < len(parts) - 1:
            body = node.body
            indent += "    "
    start = min([node.lineno] + [d.lineno for d in node.decorator_list]) - 1
    return start, node.end_lineno, indent


def _splice(source: str, target: str, new_code: str) -> str:
    """``source`` with function ``target`` replaced by ``new_code``."""
    start, end, indent = _span(source, target)
    lines = source.splitlines(keepends=True)
    code = textwrap.indent(textwrap.dedent(new_code).strip("\n") + "\n", indent)
    return "".join(lines[:start]) + code + "".join(lines[end:])


def _edit(source: str, target: str, old: str, new: str, mutant_id: str) -> str:
    """``source`` with the one occurrence of ``old`` inside function ``target`` replaced by ``new``."""
    start, end, _ = _span(source, target)
    lines = source.splitlines(keepends=True)
    body = "".join(lines[start:end])
    if body.count(old) != 1:
        raise KeyError(f"{mutant_id}: the text to edit occurs {body.count(old)} times in {target}, not once")
    return "".join(lines[:start]) + body.replace(old, new) + "".join(lines[end:])


def build(mutant: Mutant, out_dir: str, base: str = SOLUTIONS) -> str:
    """Write the mutated submission to ``out_dir`` (created) and return it."""
    os.makedirs(out_dir, exist_ok=True)
    for name in os.listdir(base):
        if name.endswith(".py"):
            shutil.copyfile(os.path.join(base, name), os.path.join(out_dir, name))
    path = os.path.join(out_dir, mutant.module + ".py")
    with open(path) as f:
        source = f.read()
    for target, code in mutant.replacements.items():
        source = _splice(source, target, code)
    for target, old, new in mutant.edits:
        source = _edit(source, target, old, new, mutant.id)
    source = source.replace("from __future__ import annotations\n", "from __future__ import annotations\n" + HELPERS, 1)
    with open(path, "w") as f:
        f.write(source)
    return out_dir


#: The given helpers under the short names the mutants' code uses (inserted at the top of the mutated module).
HELPERS = (
    "import math\n"
    "from scaffolding.checks import check_square_logits as _check_square_logits, to_numpy as _to_numpy\n"
    "from scaffolding.checks import trajectory_arrays\n"
)

#: Every catalogued mistake and every independent correct implementation, in question order (``mutants/qN.py``).
CATALOGUE: list[Mutant] = load("MUTANTS")
ALTERNATIVES: list[Mutant] = load("ALTERNATIVES")


def main() -> None:
    """Grade every catalogued mistake on its question and print a markdown table of the points it lost."""
    import tempfile

    from meta_harness import grade

    print("| mistake | question | points | lost | failing tests |")
    print("| --- | --- | --- | --- | --- |")
    for mutant in CATALOGUE:
        res = grade(build(mutant, tempfile.mkdtemp(prefix="crl-mutant-")), questions=[mutant.question])
        score, full = res["_per_question"][mutant.question]
        failing = ", ".join(t["name"].split(":")[0].split()[-1] for t in res["tests"] if t["status"] != "passed")
        print(
            f"| `{mutant.id}`: {mutant.description.replace('|', chr(92) + '|')} | {mutant.question.upper()} | "
            f"{score:g}/{full:g} | "
            f"{full - score:g} | {failing} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
