"""BENCHMARKS.md holds one section per benchmark; each benchmark rewrites only its own."""

from pathlib import Path


def write_section(path, name, body):
    """Replace (or append) the section between ``<!-- name:begin/end -->`` in ``path``."""
    path = Path(path)
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    section = f"{begin}\n{body.strip()}\n{end}"
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + section + rest.split(end, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + section + "\n"
    path.write_text(text)
