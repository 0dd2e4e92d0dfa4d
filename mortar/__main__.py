from mortar.cli import main

raise SystemExit(main())
