"""What every download shares: spreadsheet-safe CSV cells and a Content-Disposition any file name survives."""

from __future__ import annotations

import csv
import re
import unicodedata
from collections.abc import Iterable
from typing import Any, TextIO
from urllib.parse import quote

# OWASP's CSV injection guidance: a cell starting with one of these is read as a formula by spreadsheets.
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def neutralised(value: Any) -> Any:
    """A CSV cell that no spreadsheet runs as a formula: text starting with =, +, -, @, tab or CR gets a leading
    apostrophe. Numbers stay numbers (a negative coordinate is no formula); None becomes an empty cell."""
    if value is None:
        return ""
    if isinstance(value, str) and value.startswith(FORMULA_STARTS):
        return "'" + value
    return value


def attachment(filename: str) -> dict[str, str]:
    """The Content-Disposition header of a download named `filename` (RFC 6266): an ASCII fallback without quotes,
    backslashes or control characters, and the exact name UTF-8 percent-encoded (RFC 5987) for browsers that read it."""
    clean = "".join(c for c in filename if unicodedata.category(c)[0] != "C")
    ascii_name = unicodedata.normalize("NFKD", clean).encode("ascii", "ignore").decode()
    ascii_name = re.sub(r'["\\/;]', "_", ascii_name).strip() or "download"
    return {"Content-Disposition": f"attachment; filename=\"{ascii_name}\"; filename*=UTF-8''{quote(clean, safe='')}"}


class CsvRows:
    """A csv.writer whose every cell goes through `neutralised`."""

    def __init__(self, out: TextIO):
        self._writer = csv.writer(out, lineterminator="\n")

    def writerow(self, row: Iterable[Any]) -> None:
        self._writer.writerow([neutralised(cell) for cell in row])
