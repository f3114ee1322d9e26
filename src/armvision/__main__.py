from armvision.cli import main

raise SystemExit(main())
