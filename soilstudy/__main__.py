from soilstudy.cli import main

raise SystemExit(main())
