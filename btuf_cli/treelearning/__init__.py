"""Learning a behaviour tree from demonstrations (`btuf learn`): cut a demonstration where
its facts change, explain each cut by a skill, and build the tree. Pure Python on the
demonstration file and the registry's declarations; only a skill no library skill explains
(``--teach-missing``) imports numpy."""
