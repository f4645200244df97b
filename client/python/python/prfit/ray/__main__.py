"""``python -m prfit.ray synth --address ADDR [prfit synth flags]`` (:mod:`prfit.ray.synth`)."""

import sys

from .synth import main

sys.exit(main())
