"""`python -m selfmotion ...`: the same as the `selfmotion` command."""

import sys

from selfmotion.cosim import main

sys.exit(main())
