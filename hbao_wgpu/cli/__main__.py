"""`python -m hbao_wgpu.cli`: the `hbao-wgpu` command."""

import sys

from . import main

sys.exit(main())
