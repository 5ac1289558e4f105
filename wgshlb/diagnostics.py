"""Source files and the `path:line:col: error: message` diagnostics every stage reports."""

from __future__ import annotations

import bisect
import re
from array import array
from dataclasses import dataclass, field

_NEWLINE = re.compile("\n")


@dataclass
class SourceFile:
    """A source file's text with line and column lookups by character offset."""

    path: str
    text: str
    # The offset each line starts at, packed: 4 or 8 bytes a line, not a list's ~36.
    _line_starts: array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        starts = array("I" if len(self.text) < 2**32 else "q", [0])
        starts.extend(newline.end() for newline in _NEWLINE.finditer(self.text))
        self._line_starts = starts

    def position(self, offset: int) -> tuple[int, int]:
        """1-based (line, column) of a character offset."""
        offset = max(0, min(offset, len(self.text)))
        line = bisect.bisect_right(self._line_starts, offset) - 1
        return line + 1, offset - self._line_starts[line] + 1

    def offset_of(self, line: int, col: int) -> int:
        """Character offset of a 1-based (line, column)."""
        return self._line_starts[line - 1] + col - 1

    def line_text(self, line: int) -> str:
        start = self._line_starts[line - 1]
        end = self.text.find("\n", start)
        return self.text[start : end if end >= 0 else len(self.text)].rstrip("\r")


@dataclass(frozen=True)
class Diagnostic:
    path: str
    line: int
    col: int
    message: str
    severity: str = "error"
    source_line: str | None = None

    def format(self) -> str:
        head = f"{self.path}:{self.line}:{self.col}: {self.severity}: {self.message}"
        if self.source_line is None:
            return head
        # Tabs are kept so the caret lines up under the same character in a terminal.
        prefix = "".join(c if c == "\t" else " " for c in self.source_line[: self.col - 1])
        return f"{head}\n    {self.source_line}\n    {prefix}^"


def at(source: SourceFile, offset: int, message: str) -> Diagnostic:
    """A diagnostic at a character offset of `source`, with its source line for the caret."""
    line, col = source.position(offset)
    return Diagnostic(source.path, line, col, message, source_line=source.line_text(line))


class DiagnosticError(Exception):
    """Raised by a stage that found errors; carries all of them."""

    def __init__(self, diagnostics: list[Diagnostic]) -> None:
        super().__init__("\n".join(d.format() for d in diagnostics))
        self.diagnostics = diagnostics
