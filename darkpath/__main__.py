from darkpath.cli import main

raise SystemExit(main())
