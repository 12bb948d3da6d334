"""Input errors that say where the problem is and what was expected."""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """Bad user input: a file, a row, a column or key, what was expected, what was found.

    ``row`` is the 1-based line number in the file as a text editor shows it (the header
    is line 1 of a CSV file). ``column`` is a CSV column name or a TOML key path.
    """

    def __init__(
        self,
        expected: str,
        *,
        file: str | Path | None = None,
        row: int | None = None,
        column: str | None = None,
        found: object = None,
    ):
        self.file = None if file is None else str(file)
        self.row = row
        self.column = column
        self.expected = expected
        self.found = found
        where = []
        if self.file is not None:
            where.append(self.file)
        if row is not None:
            where.append(f"line {row}")
        if column is not None:
            where.append(f"column/key '{column}'")
        msg = ", ".join(where) + ": " if where else ""
        msg += f"expected {expected}"
        if found is not None:
            msg += f", found {found!r}"
        super().__init__(msg)
