from redbot_hil.cli import main

raise SystemExit(main())
