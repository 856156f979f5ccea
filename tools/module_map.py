"""Print the README's one-line-per-module map (first line of each module docstring).

    python tools/module_map.py            # print the map
    python tools/module_map.py --check    # exit 1 when README.md's map is out of date
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ["pss_spec", "pss_codegen", "pss_check", "sim", "policy", "pss_eval"]
BEGIN, END = "<!-- module-map:begin -->", "<!-- module-map:end -->"


def module_map() -> str:
    lines = []
    for pkg in PACKAGES:
        base = ROOT / pkg
        if not base.is_dir():
            continue
        for path in sorted(base.rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if "/generated/" in rel and path.name != "__init__.py":
                doc = "generated from the spec by pss-codegen (do not edit)"
            else:
                tree = ast.parse(path.read_text(encoding="utf-8"))
                doc = (ast.get_docstring(tree) or "").strip().splitlines()
                doc = doc[0] if doc else ""
            lines.append(f"- `{rel}` — {doc}")
    return "\n".join(lines)


def main() -> int:
    text = module_map()
    if "--check" in sys.argv:
        readme = (ROOT / "README.md").read_text(encoding="utf-8")
        current = readme.split(BEGIN, 1)[1].split(END, 1)[0].strip() if BEGIN in readme else ""
        if current != text.strip():
            print("README.md module map is stale: run python tools/module_map.py --write", file=sys.stderr)
            return 1
        return 0
    if "--write" in sys.argv:
        readme_path = ROOT / "README.md"
        readme = readme_path.read_text(encoding="utf-8")
        head, rest = readme.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        readme_path.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}", encoding="utf-8")
        return 0
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
