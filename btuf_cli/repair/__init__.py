"""`btuf repair`: the thesis's update loop run by btuf itself. A tree is measured over
seeded episodes; btuf's own advice (the failed runs' suggestions, the check's fixes and
the moves and parameter resets they imply) gives candidate edits; each is tried on a
scratch copy over the same episodes; the best is kept only when it raises the goal rate
and also beats the tree on fresh seeds; and the loop repeats until the target or the
edit budget.

candidates.py gathers the edits, evaluate.py measures a tree, search.py decides,
report.py tells. Nothing here imports a command module: the command hands in how an
edit is made.
"""
