import sys

from usdretarget.samples.shot import main

sys.exit(main())
