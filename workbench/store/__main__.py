"""``python -m workbench.store [OUT_DIR]``: regenerate the JSON schema files (default schemas/store)."""

from workbench.store.schemas import main

raise SystemExit(main())
