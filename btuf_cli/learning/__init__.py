"""Teaching skills by demonstration: demonstration files, fitting movement primitives,
learned-skill files. Only ``teach`` and ``primitive`` import numpy and movement_primitives."""
