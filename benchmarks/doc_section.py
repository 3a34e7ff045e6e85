"""Writing one benchmark's section of ``docs/benchmarks.md``, leaving the others alone.

Every script in ``benchmarks/`` owns one or more sections, each a ``## `` heading and the
text up to the next ``## `` heading; ``--write-docs`` replaces its own (or appends it at the
end when it is new).

Examples
--------
>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "b.md"
>>> _ = p.write_text("# Benchmarks\\n\\n## A\\nold\\n\\n## B\\nkept\\n")
>>> write_section(p, "## A", "## A\\nnew\\n")  # doctest: +ELLIPSIS
wrote '## A' to ...
>>> p.read_text()
'# Benchmarks\\n\\n## A\\nnew\\n\\n## B\\nkept\\n'
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["write_section"]


def write_section(path: Path, title: str, text: str) -> None:
    """Replace the section headed ``title`` of ``path`` by ``text`` (which starts with that
    heading), or append ``text`` when the file has no such section."""
    path = Path(path)
    doc = path.read_text() if path.exists() else "# Benchmarks\n"
    block = text.rstrip("\n") + "\n"
    pattern = re.compile(rf"^{re.escape(title)}\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(doc):
        doc = pattern.sub(lambda _m: block + "\n", doc).rstrip("\n") + "\n"
    else:
        doc = doc.rstrip("\n") + "\n\n" + block
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(doc)
    print(f"wrote {title!r} to {path}")
