"""Running a tree: compiling it to py_trees, ticking it in a simulator, episodes, the live view, what a run reports and suggests."""
