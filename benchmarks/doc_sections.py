"""Writing a generated section into a doc, between its markers: the one place the benchmark scripts do it.

One marker style: ``<!-- NAME:begin -->`` … ``<!-- NAME:end -->`` (:func:`markers`); :func:`write_named`
writes a text between the markers of ``NAME``, :func:`write_block` a list of lines.
``write_section(doc, section, begin, end)``: ``section`` starts with ``begin`` and ends with ``end``; the
text between the markers' first occurrences in ``doc`` (markers included) is replaced by it, or, without
the markers, the section is inserted before the marker ``before`` when given and present, else appended.
The file is written atomically (a crash never leaves a half-written doc).
"""

from __future__ import annotations

from pathlib import Path


def write_section(doc: Path, section: str, begin: str, end: str, before: str | None = None,
                  title: str = "# Benchmarks\n") -> None:
    from rtdepth.utils import write_bytes_atomic

    if not (section.startswith(begin) and section.rstrip("\n").endswith(end)):
        raise ValueError(f"section for {doc} must start with {begin!r} and end with {end!r}")
    text = doc.read_text(encoding="utf-8") if doc.is_file() else title
    if begin in text and end in text[text.index(begin):]:
        pre, rest = text.split(begin, 1)
        text = pre + section.rstrip("\n") + rest.split(end, 1)[1]
    elif before is not None and before in text:
        text = text.replace(before, section.rstrip("\n") + "\n\n" + before, 1)
    else:
        text = text.rstrip("\n") + "\n\n" + section.rstrip("\n") + "\n"
    doc.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(doc, text.encode("utf-8"))


def markers(name: str) -> tuple[str, str]:
    """``("<!-- NAME:begin -->", "<!-- NAME:end -->")``: the markers of the generated section ``NAME``."""
    if not name or "-->" in name or "\n" in name:
        raise ValueError(f"a section name is one line without '-->', got {name!r}")
    return f"<!-- {name}:begin -->", f"<!-- {name}:end -->"


def write_named(doc: Path, name: str, text: str, before: str | None = None) -> None:
    """``text`` between the markers of ``name`` in ``doc`` (:func:`write_section`)."""
    begin, end = markers(name)
    write_section(doc, f"{begin}\n{text}\n{end}", begin, end, before=before)


def write_block(doc: Path, name: str, lines: list[str]) -> None:
    """``lines`` between the markers of ``name`` (one line each, around them)."""
    write_named(doc, name, "\n".join(lines))
