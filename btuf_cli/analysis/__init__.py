"""`btuf check`: what a tree's declared facts say before any run."""
