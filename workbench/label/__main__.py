"""``python -m workbench.label [OUT_DIR]``: regenerate the label schema files (default schemas/labels)."""

import sys
from pathlib import Path

from workbench.label.vocabulary import write_label_schema_files


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    for path in write_label_schema_files(Path(args[0]) if args else Path("schemas") / "labels"):
        sys.stdout.write(f"{path}\n")
    return 0


raise SystemExit(main())
